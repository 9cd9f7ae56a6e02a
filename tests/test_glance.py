"""The glance: a whole-image code that survives changes of light, and its use in the index."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snapnav.core.camera import CameraModel
from snapnav.core.features import THUMBNAIL_PX, describe, thumbnail
from snapnav.core.localize.glance import (
    GlanceConfig,
    fused_scores,
    node_code,
    normalised,
    query_codes,
    robust_z,
    similarities,
)
from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError

CFG = GlanceConfig()


def scene(seed: int, w: int = 80, h: int = 60) -> np.ndarray:
    """A grey picture with structure at the glance's scale (smoothed blocks, an edge)."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(20, 200, (h // 6, w // 6)).astype(np.float32)
    img = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(img, 0, 255).astype(np.uint8)


def sim(a: np.ndarray, b: np.ndarray, config: GlanceConfig = CFG) -> float:
    q = query_codes(a, config)
    assert q is not None
    return float(similarities(node_code(b, config)[None, :], q, config)[0])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    gain=st.floats(0.3, 1.2),
    offset=st.floats(-5, 10),
    gamma=st.floats(0.6, 1.6),
)
def test_a_change_of_light_keeps_the_glance(
    seed: int, gain: float, offset: float, gamma: float
) -> None:
    """Exposure, offset and gamma (no clipping) leave the code nearly unchanged, while another
    place of the same kind is far."""
    img = scene(seed)
    lit = 255.0 * (np.clip(img * gain + offset, 1, 254) / 255.0) ** gamma
    changed = np.clip(lit, 0, 255).astype(np.uint8)
    assert sim(changed, img) > 0.85
    assert sim(scene(seed + 1), img) < 0.6


def test_a_small_turn_is_searched_and_a_large_one_is_not() -> None:
    wide = scene(3, w=200, h=60)
    node = wide[:, 60:140]
    # a turn of 2.5 thumbnail pixels = 1 glance pixel (80 → 32 columns)
    assert sim(wide[:, 62:142], node) > 0.9
    without_search = GlanceConfig(shift=0)
    assert sim(wide[:, 65:145], node) > sim(wide[:, 65:145], node, without_search) + 0.1


def test_bad_input_gives_no_code() -> None:
    assert query_codes(None, CFG) is None
    assert query_codes(np.zeros((0, 5), np.uint8), CFG) is None
    assert query_codes(np.full((60, 80), np.nan, np.float32), CFG) is None
    assert normalised(np.zeros((4, 4, 3), np.uint8), CFG) is None
    assert not node_code(None, CFG).any()
    flat = node_code(np.full((60, 80), 128, np.uint8), CFG)
    assert flat.shape == (CFG.code_size,)
    assert not flat.any()  # uniform: similar to nothing
    for bad in ({"width": 4}, {"window": 4}, {"shift": 20}, {"height": 1000}):
        with pytest.raises(ConfigError):
            GlanceConfig(**bad)


def test_thumbnail_and_describe() -> None:
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    t = thumbnail(bgr)
    assert t is not None
    assert t.shape == (THUMBNAIL_PX[1], THUMBNAIL_PX[0])
    assert t.dtype == np.uint8
    grey_first = cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), THUMBNAIL_PX,
                            interpolation=cv2.INTER_AREA)  # fmt: skip
    assert np.abs(t.astype(int) - grey_first).max() <= 1  # linear: the order does not matter
    assert thumbnail(np.zeros((10, 10), np.float32)) is None
    assert thumbnail(np.zeros((10, 10, 4), np.uint8)) is None
    cam = CameraModel(fx=160, fy=160, cx=79.5, cy=59.5, width=160, height=120)
    view = describe(bgr, camera=cam)
    assert view.thumbnail is not None
    assert view.thumbnail.shape == (60, 80)
    assert view.subset(np.arange(min(3, view.n))).thumbnail is view.thumbnail
    with pytest.raises(InputError, match="thumbnail"):
        dataclasses.replace(View.empty("brisk", 160, 120), thumbnail=np.zeros((2, 2)))


def test_robust_z_and_fusion() -> None:
    bow = np.array([0.1] * 98 + [0.5, 0.2])
    glance = np.array([0.0] * 50 + [0.9] + [0.0] * 49)
    fused = fused_scores(bow, glance)
    assert {int(np.argmax(fused)), int(np.argsort(fused)[-2])} == {50, 98}
    assert np.array_equal(fused_scores(bow, None), bow)
    assert not robust_z(np.ones(7)).any()
    assert robust_z(np.zeros(0)).size == 0


def _random_view(rng: np.random.Generator, thumb: np.ndarray | None) -> View:
    n = 150
    return View(
        uv=rng.uniform(0, 300, (n, 2)), size=np.full(n, 8, np.float32),
        angle=np.zeros(n, np.float32), response=np.ones(n, np.float32),
        octave=np.zeros(n, np.int32), descriptors=rng.integers(0, 256, (n, 64), dtype=np.uint8),
        depth_m=np.ones(n), depth_valid=np.ones(n, bool), feature_type="brisk",
        image_width=320, image_height=240, thumbnail=thumb,
    )  # fmt: skip


def test_the_index_finds_a_place_by_its_picture_when_the_words_say_nothing() -> None:
    """Queries whose descriptors share nothing with any node (every word moved) are found by
    their brightened thumbnail; the same index without the glance cannot find them; the codes
    survive storing."""
    rng = np.random.default_rng(5)
    thumbs = [scene(100 + i) for i in range(60)]
    views = [_random_view(rng, None) for _ in thumbs]
    cfg = PlaceIndexConfig(branching=8, depth=2, shortlist=3, neighbourhood=1, separation=2)
    index = PlaceIndex.build(views, cfg, thumbnails=thumbs)
    assert index.has_glance
    plain = PlaceIndex.build(views, PlaceIndexConfig(**{**cfg.__dict__, "glance": False}),
                             thumbnails=thumbs)  # fmt: skip
    assert not plain.has_glance
    found = plain_found = 0
    for i in range(0, 60, 5):
        bright = np.clip(thumbs[i].astype(np.float32) * 1.6 + 10, 0, 255).astype(np.uint8)
        query = _random_view(rng, bright)
        found += int(i in index.shortlist(query).nodes)
        plain_found += int(i in plain.shortlist(query).nodes)
    assert found == 12
    assert plain_found <= 3  # chance: 3 of 60 nodes
    back = PlaceIndex.from_bytes(index.to_bytes(), cfg)
    assert back.has_glance
    q = _random_view(rng, thumbs[17])
    assert np.allclose(back.glance_scores(q), index.glance_scores(q), atol=2e-3)  # int8 codes
    # other glance options than stored: codes dropped (made afresh by the caller), not misused
    other = PlaceIndexConfig(**{**cfg.__dict__, "glance_width": 40, "glance_height": 30})
    assert not PlaceIndex.from_bytes(index.to_bytes(), other).has_glance
    assert index.glance_scores(_random_view(rng, None)) is None


def test_damaged_glance_codes_are_refused() -> None:
    from snapnav.core.localize.place_index import _pack_arrays, _unpack_arrays

    rng = np.random.default_rng(1)
    thumbs = [scene(i) for i in range(20)]
    index = PlaceIndex.build([_random_view(rng, None) for _ in thumbs],
                             PlaceIndexConfig(branching=4, depth=2), thumbnails=thumbs)  # fmt: skip
    arrays = dict(_unpack_arrays(index.to_bytes()))
    codes, scale = arrays["glance"], arrays["glance_scale"]
    for bad in (
        {"glance": codes[:5]},  # fewer nodes than the index
        {"glance": codes.astype(np.float32)},  # another type
        {"glance_scale": scale[:5]},
        {"glance_scale": np.full_like(scale, math.nan)},
        {"glance_scale": -scale},
    ):
        with pytest.raises(InputError, match="glance"):
            PlaceIndex.from_bytes(_pack_arrays({**arrays, **bad}))
    no_scale = {k: v for k, v in arrays.items() if k != "glance_scale"}
    with pytest.raises(InputError, match="glance"):  # int8 codes without their scale
        PlaceIndex.from_bytes(_pack_arrays(no_scale))


def test_an_index_stored_with_float16_glance_codes_still_loads() -> None:
    """Indexes stored before the int8 codes kept them as float16: they load the same."""
    from snapnav.core.localize.place_index import _pack_arrays, _unpack_arrays

    rng = np.random.default_rng(3)
    thumbs = [scene(i) for i in range(20)]
    index = PlaceIndex.build([_random_view(rng, None) for _ in thumbs],
                             PlaceIndexConfig(branching=4, depth=2), thumbnails=thumbs)  # fmt: skip
    arrays = {k: v for k, v in _unpack_arrays(index.to_bytes()).items() if k != "glance_scale"}
    arrays["glance"] = index._glances.astype(np.float16)  # the earlier format
    old = PlaceIndex.from_bytes(_pack_arrays(arrays))
    q = _random_view(rng, thumbs[4])
    assert np.allclose(old.glance_scores(q), index.glance_scores(q), atol=2e-3)
    arrays["glance"] = np.full_like(arrays["glance"], np.nan)
    with pytest.raises(InputError, match="glance"):
        PlaceIndex.from_bytes(_pack_arrays(arrays))


def test_a_map_indexed_before_the_glance_gets_it_from_its_thumbnails(tmp_path: Path) -> None:
    import snapnav
    from snapnav.core.localize.search import PLACE_INDEX_KEY, stored_index
    from snapnav.core.path import MapMetadata

    cam = CameraModel(fx=320, fy=320, cx=159.5, cy=119.5, width=320, height=240)
    rng = np.random.default_rng(2)
    thumbs = [scene(300 + i) if i % 7 else None for i in range(40)]
    with snapnav.PathMap.create(tmp_path / "m.snapmap", MapMetadata(camera=cam)) as m:
        for i, t in enumerate(thumbs):
            m.append(_random_view(rng, None), float(i), thumbnail=t)
        old = PlaceIndexConfig(branching=4, depth=2, glance=False)
        m.store_derived(PLACE_INDEX_KEY, PlaceIndex.build(m.views(), old).to_bytes())
    m = snapnav.PathMap.open(tmp_path / "m.snapmap")
    got = m.thumbnails()
    assert [g is None for g in got] == [t is None for t in thumbs]
    assert all(g is None or np.array_equal(g, m.thumbnail(i)) for i, g in enumerate(got))
    index = stored_index(m, PlaceIndexConfig(branching=4, depth=2))
    assert index is not None
    assert index.has_glance
    q = _random_view(rng, thumbs[15])
    assert int(np.argmax(index.glance_scores(q))) == 15
    m.close()


def _covered(img: np.ndarray, seed: int) -> np.ndarray:
    """``img`` with its upper left quarter covered by foliage: fine, high-contrast texture."""
    rng = np.random.default_rng(seed)
    out = img.copy()
    h, w = img.shape
    out[: h // 2, : w // 2] = rng.integers(0, 256, (h // 2, w // 2), dtype=np.uint8)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_a_covered_quarter_costs_the_blocks_it_covers_not_the_whole_glance(seed: int) -> None:
    """A season's foliage over a quarter of the picture: the glance in blocks (the worst
    quarter not counted) keeps the place close and far above another place; one block (the
    glance of indexes stored before blocks) loses much of it."""
    whole = GlanceConfig(rows=1, cols=1, keep=1.0)
    img = scene(seed)
    seen = _covered(img, seed)
    assert sim(seen, img) > 0.9
    assert sim(seen, img) > sim(seen, img, whole) + 0.2
    assert sim(seen, img) > sim(scene(seed + 50), img) + 0.4


def test_blocks_must_divide_the_crop_and_keep_is_a_share() -> None:
    assert GlanceConfig(rows=1, cols=1, keep=1.0).kept == 1
    assert GlanceConfig().blocks == 12
    assert GlanceConfig().kept == 9
    for bad in ({"rows": 5}, {"cols": 3}, {"rows": 0}, {"keep": 0.0}, {"keep": 1.5}):
        with pytest.raises(ConfigError):
            GlanceConfig(**bad)
    with pytest.raises(ConfigError):
        PlaceIndexConfig(glance_cols=5)


def test_an_index_stored_before_glance_blocks_reads_its_codes_as_one_block() -> None:
    """An index stored before blocks existed has no block options in its header: its codes
    are one block, all kept, and are used as such; asked for blocks, they are cut into blocks
    without the thumbnails, and score as codes made in blocks from the thumbnails do."""
    import json

    from snapnav.core.localize.place_index import _pack_arrays, _unpack_arrays

    rng = np.random.default_rng(8)
    thumbs = [scene(200 + i) for i in range(20)]
    one = PlaceIndexConfig(branching=4, depth=2, glance_rows=1, glance_cols=1, glance_keep=1.0)
    index = PlaceIndex.build([_random_view(rng, None) for _ in thumbs], one, thumbnails=thumbs)
    arrays = dict(_unpack_arrays(index.to_bytes()))
    header = json.loads(str(arrays["config"]))
    for key in ("glance_rows", "glance_cols", "glance_keep"):
        del header[key]
    arrays["config"] = np.array(json.dumps(header))
    before = _pack_arrays(arrays)
    back = PlaceIndex.from_bytes(before)
    assert back.config.glance_rows == back.config.glance_cols == 1
    q = _random_view(rng, _covered(thumbs[6], 1))
    assert np.allclose(back.glance_scores(q), index.glance_scores(q), atol=2e-3)
    blocks = PlaceIndexConfig(branching=4, depth=2)
    converted = PlaceIndex.from_bytes(before, blocks)
    assert converted.has_glance
    made = PlaceIndex.build([_random_view(rng, None) for _ in thumbs], blocks, thumbnails=thumbs)
    for probe in (q, _random_view(rng, thumbs[11]), _random_view(rng, scene(999))):
        assert np.allclose(converted.glance_scores(probe), made.glance_scores(probe), atol=0.02)
    # codes made in blocks cannot be made one block again: dropped, not misread
    stored_blocks = PlaceIndex.build([_random_view(rng, None) for _ in thumbs], blocks,
                                     thumbnails=thumbs).to_bytes()  # fmt: skip
    assert not PlaceIndex.from_bytes(stored_blocks, one).has_glance
    other_keep = PlaceIndexConfig(branching=4, depth=2, glance_keep=0.5)
    assert PlaceIndex.from_bytes(stored_blocks, other_keep).has_glance  # keep is not in codes


def test_reblocked_is_exact_only_where_it_can_be() -> None:
    """Codes made one block, cut into blocks, equal codes made in blocks from the same
    thumbnail; other sizes, or blocks into other blocks, are refused."""
    from snapnav.core.localize.glance import reblocked

    one = GlanceConfig(rows=1, cols=1, keep=1.0)
    codes = np.stack([node_code(scene(i), one) for i in range(5)])
    direct = np.stack([node_code(scene(i), CFG) for i in range(5)])
    cut = reblocked(codes, one, CFG)
    assert cut is not None
    assert np.allclose(cut, direct, atol=1e-5)
    assert reblocked(codes, one, GlanceConfig(width=40, height=30, rows=1, cols=1)) is None
    assert reblocked(direct, CFG, GlanceConfig(rows=2, cols=2)) is None
    assert reblocked(direct, CFG, GlanceConfig(keep=0.5)) is direct


def test_the_second_look_takes_the_glance_places_in_turn_with_the_fused_ranking() -> None:
    """Words with a long tail of high scores at look-alike places bury, in the fused maximum,
    the place the glance alone ranks first; the second look still homes to it."""
    from snapnav.core.localize.place_index import _distinct_peaks

    n, true = 2000, 1234
    rng = np.random.default_rng(9)
    cfg = PlaceIndexConfig(branching=4, depth=2, shortlist=2, separation=12)
    index = PlaceIndex.build([_random_view(rng, None) for _ in range(n)], cfg,
                             thumbnails=[scene(7)] * n)  # fmt: skip
    words = rng.uniform(0.0, 0.01, n)
    words[np.arange(40, 1960, 40)] = 0.5 * 1.08 ** np.arange(48)  # 48 look-alikes, heavy tail
    glance = rng.normal(0.0, 0.05, n)
    glance[true] = 0.16
    index.scores = lambda view: words  # type: ignore[method-assign]
    index.glance_scores = lambda view: glance  # type: ignore[method-assign]
    query = _random_view(rng, scene(7))
    fused_first = _distinct_peaks(fused_scores(words, glance), 2 + 6, 12)
    assert not (np.abs(fused_first - true) <= 12).any()  # the fused ranking alone misses it
    look = index.shortlist(query, more=6)
    assert true in look.more
    assert len(look.more) == 6
    taken = np.concatenate([look.nodes, look.more])
    gaps = np.abs(taken[:, None] - taken[None, :]) + 99 * np.eye(taken.size, dtype=int)
    assert gaps.min() > 12  # distinct places


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    flat=st.integers(0, 255),
    rows=st.sampled_from([1, 2, 3, 4, 6]),
    cols=st.sampled_from([1, 2, 4, 7]),
    keep=st.floats(0.05, 1.0),
)
def test_block_similarities_are_finite_and_bounded(
    seed: int, flat: int, rows: int, cols: int, keep: float
) -> None:
    """Any thumbnails — textured, uniform, saturated, partly uniform — give similarities in
    [−1, 1] for any block layout, and a picture is most similar to itself."""
    cfg = GlanceConfig(rows=rows, cols=cols, keep=keep)
    rng = np.random.default_rng(seed)
    half = scene(seed).copy()
    half[:, :40] = flat
    thumbs = [scene(seed), np.full((60, 80), flat, np.uint8), half,
              rng.integers(0, 256, (60, 80), dtype=np.uint8)]  # fmt: skip
    codes = np.stack([node_code(t, cfg) for t in thumbs])
    assert np.isfinite(codes).all()
    for i, t in enumerate(thumbs):
        q = query_codes(t, cfg)
        assert q is not None
        c = similarities(codes, q, cfg)
        assert c.shape == (4,)
        assert np.isfinite(c).all()
        assert (np.abs(c) <= 1.0 + 1e-5).all()
        if i != 1:  # the uniform picture has no code: similar to nothing, itself included
            assert c[i] >= c.max() - 1e-4  # float32: another picture may tie (a shared half)


@pytest.mark.parametrize(
    "fields",
    [{"glance_rows": 5}, {"glance_cols": "4"}, {"glance_keep": float("nan")}, {"glance_keep": 2}],
)
def test_a_stored_index_with_damaged_block_options_is_refused(fields: dict[str, object]) -> None:
    """Block options in a stored header that no configuration could have written (a foreign
    or damaged map) make the index unreadable — the caller builds it afresh — not a crash."""
    import json

    from snapnav.core.localize.place_index import _pack_arrays, _unpack_arrays

    rng = np.random.default_rng(12)
    thumbs = [scene(300 + i) for i in range(12)]
    index = PlaceIndex.build([_random_view(rng, None) for _ in thumbs],
                             PlaceIndexConfig(branching=4, depth=2), thumbnails=thumbs)  # fmt: skip
    arrays = dict(_unpack_arrays(index.to_bytes()))
    header = {**json.loads(str(arrays["config"])), **fields}
    arrays["config"] = np.array(json.dumps(header))
    with pytest.raises(InputError, match="not a stored place index"):
        PlaceIndex.from_bytes(_pack_arrays(arrays))
