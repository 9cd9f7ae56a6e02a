"""Appearance change of the repeat run: the image effects, the season's textures, the presets."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from snapnav.errors import InputError
from snapnav.sim import textures
from snapnav.sim.appearance import (
    COMBINATIONS,
    PRESETS,
    Appearance,
    Season,
    appearance_preset,
    apply_appearance,
    combine,
    recolour,
    season_world,
)
from snapnav.sim.worlds import World


def grey_render(value: int = 60, h: int = 24, w: int = 32) -> np.ndarray:
    return np.full((h, w, 3), value, np.uint8)


def test_the_teach_appearance_changes_nothing() -> None:
    rgb = grey_render()
    assert apply_appearance(rgb, Appearance(), 3.0) is rgb
    assert not PRESETS["same"].changes_image


def test_exposure_scales_by_two_to_the_ev_and_clips() -> None:
    out = apply_appearance(grey_render(60), Appearance(exposure_ev=1.0), 0.0)
    assert np.all(out == 120)
    out = apply_appearance(grey_render(200), Appearance(exposure_ev=1.5), 0.0)
    assert np.all(out == 255)  # highlights clip, as a real sensor's do
    out = apply_appearance(grey_render(200), Appearance(exposure_ev=-1.5), 0.0)
    assert np.all(np.abs(out.astype(int) - round(200 / 2**1.5)) <= 1)


def test_gamma_maps_mid_grey_by_the_power_law() -> None:
    out = apply_appearance(grey_render(128), Appearance(gamma=0.5), 0.0)
    assert np.all(np.abs(out.astype(float) - 255 * (128 / 255) ** 0.5) <= 1)


def test_hunting_exposure_oscillates_with_time() -> None:
    a = Appearance(hunting_ev=1.0, hunting_period_s=4.0)
    rgb = grey_render(60)
    at = [float(apply_appearance(rgb, a, t).mean()) for t in (0.0, 1.0, 3.0)]
    assert at[0] == pytest.approx(60, abs=1)  # sin 0 = 0
    assert at[1] == pytest.approx(120, abs=1)  # +1 EV at a quarter period
    assert at[2] == pytest.approx(30, abs=1)  # −1 EV at three quarters


def test_shadows_darken_bands_that_move() -> None:
    a = Appearance(shadow_depth=0.5, shadow_period_px=40.0)
    rgb = grey_render(200, 48, 64)
    first, later = apply_appearance(rgb, a, 0.0), apply_appearance(rgb, a, 1.0)
    assert first.min() < 120 < first.max()  # lit and shaded parts
    assert not np.array_equal(first, later)


def test_sun_gradient_lights_one_side() -> None:
    out = apply_appearance(grey_render(100), Appearance(sun_gradient=0.3), 0.0)
    assert out[:, 0].mean() < 80 < 120 < out[:, -1].mean()


def test_bad_appearance_values_are_refused() -> None:
    with pytest.raises(InputError, match="gamma"):
        Appearance(gamma=0.0)
    with pytest.raises(InputError, match="shadow_depth"):
        Appearance(shadow_depth=1.0)
    with pytest.raises(InputError, match="H×W×3"):
        apply_appearance(np.zeros((4, 4), np.uint8), Appearance(exposure_ev=1.0), 0.0)


def test_presets_are_named_and_described_and_unknown_names_fail_clearly() -> None:
    for name, preset in PRESETS.items():
        assert preset.name == name
        assert preset.description
    assert {"bright", "dark", "dusk", "gamma", "hunting", "shadows", "season"} <= set(PRESETS)
    assert appearance_preset("dusk") is PRESETS["dusk"]
    with pytest.raises(InputError, match="unknown appearance 'noon'"):
        appearance_preset("noon")


def test_season_recolours_and_covers_textures_reproducibly() -> None:
    tex = textures.mosaic(96, 64, seed=2)
    season = Season(hue_deg=40.0, saturation=0.6, wash=0.25, replaced=0.25, seed=1)
    a, b = recolour(tex, season), recolour(tex, season)
    assert np.array_equal(a, b)
    assert a.shape == tex.shape
    assert a.dtype == np.uint8
    unchanged = np.all(np.abs(a.astype(int) - tex.astype(int)) <= 2, axis=2)
    assert unchanged.mean() < 0.2


def test_season_world_replaces_every_image_asset() -> None:
    png = textures.png_bytes(textures.paint(16, 16, (200, 40, 40)))
    world = World("w", "<mujoco/>", {"a.png": png, "notes.txt": b"plain"}, 1.0)
    changed = season_world(world, Season(hue_deg=120.0))
    assert changed.assets["notes.txt"] == b"plain"
    bgr = cv2.imdecode(np.frombuffer(changed.assets["a.png"], np.uint8), cv2.IMREAD_COLOR)
    assert bgr[..., 1].mean() > bgr[..., 2].mean()  # red rotated by 120° is green


def test_presets_combine_into_one_pass_of_the_image_effects() -> None:
    both = appearance_preset("dusk+season")
    dusk, season = PRESETS["dusk"], PRESETS["season"]
    assert both.name == "dusk+season"
    assert both.season == season.season
    assert both.exposure_ev == dusk.exposure_ev + season.exposure_ev
    assert both.gamma == dusk.gamma
    assert both.tint == dusk.tint
    # one pass equals the two image effects one after the other where nothing clips
    rng = np.random.default_rng(3)
    rgb = rng.integers(20, 120, (12, 16, 3), dtype=np.uint8)
    bright_dark = combine(PRESETS["gamma"], Appearance("half", "", exposure_ev=-1.0))
    one = apply_appearance(rgb, bright_dark, 0.0).astype(int)
    two = apply_appearance(
        apply_appearance(rgb, Appearance("half", "", exposure_ev=-1.0), 0.0),
        PRESETS["gamma"], 0.0,
    ).astype(int)  # fmt: skip
    assert np.abs(one - two).max() <= 2  # two roundings to uint8 against one
    assert appearance_preset("same+bright") is PRESETS["bright"]
    shadows = appearance_preset("bright+shadows")
    assert shadows.shadow_depth == PRESETS["shadows"].shadow_depth
    assert shadows.exposure_ev == 1.5
    assert shadows.sun_gradient == PRESETS["shadows"].sun_gradient


def test_combinations_that_mean_nothing_fail_clearly() -> None:
    with pytest.raises(InputError, match="both have a season"):
        combine(PRESETS["season"], Appearance("winter", "", season=Season(wash=0.5)))
    with pytest.raises(InputError, match="both have moving shadows"):
        combine(PRESETS["shadows"], Appearance("clouds", "", shadow_depth=0.2))
    with pytest.raises(InputError, match="names one appearance twice"):
        appearance_preset("dusk+dusk")
    with pytest.raises(InputError, match="unknown appearance 'noon'"):
        appearance_preset("dusk+noon")
    with pytest.raises(InputError, match="sun_gradient"):
        combine(Appearance("left", "", sun_gradient=-0.6), Appearance("far", "", sun_gradient=-0.6))
    for name in COMBINATIONS:
        assert appearance_preset(name).name == name
