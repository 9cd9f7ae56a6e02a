"""The YAML configuration: generic, type-checked reading of the frozen config dataclasses."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
import yaml
from numpy.typing import NDArray

from snapnav.config import (
    dump_config,
    field_docs,
    from_mapping,
    load_config,
    parse_config,
    read_config,
    to_plain,
)
from snapnav.core.arbiter.config import ArbiterConfig, LimitsConfig
from snapnav.core.camera import kinect_camera
from snapnav.errors import ConfigError
from snapnav.io.messages import JoyMapping


class Mode(enum.Enum):
    FAST = "fast"
    CAREFUL = "careful"


@dataclass(frozen=True)
class Inner:
    """A stand-in for HomingConfig.

    Attributes:
        gain: the homing gain λ; must be positive.
        count: how many things.
        flag: a switch.
        mode: how hard to try
    """

    gain: float = 1.0
    count: int = 3
    flag: bool = False
    mode: Mode = Mode.FAST
    fallback_m: float | None = None

    def __post_init__(self) -> None:
        if not self.gain > 0:
            raise ConfigError(f"gain must be > 0, got {self.gain}")


@dataclass(frozen=True, eq=False)
class StandIn:
    """A stand-in for NavigatorConfig."""

    variant: Literal["sparse", "dense"] = "dense"
    robot: Literal["diff_drive", "boat"] = "diff_drive"
    homing: Inner = field(default_factory=Inner)
    arbiter: ArbiterConfig = field(default_factory=ArbiterConfig)
    offsets: tuple[float, float] = (0.0, 0.0)
    names: tuple[str, ...] = ("a",)
    params: dict[str, Any] = field(default_factory=dict)
    weights: NDArray[np.float64] = field(default_factory=lambda: np.ones(3))


def parse(text: str) -> Any:
    return parse_config(yaml.safe_load(text), root=StandIn, source="cfg.yaml")


def test_default_file_round_trips() -> None:
    text = dump_config(root=StandIn)
    settings = parse(text)
    assert to_plain(settings.navigator) == to_plain(StandIn())
    assert settings.camera is None
    assert settings.joy == JoyMapping()
    assert "# the homing gain λ; must be positive." in text  # Attributes: section
    assert "# how hard to try" in text
    assert "mode: fast" in text


def test_custom_values_round_trip_with_camera(tmp_path: Path) -> None:
    nav = StandIn(
        variant="sparse", homing=Inner(gain=0.5, mode=Mode.CAREFUL, fallback_m=2.0),
        arbiter=ArbiterConfig(limits=LimitsConfig(max_vx_mps=0.3)), offsets=(1.0, -2.0),
        names=("x", "y"), params={"threshold": 30}, weights=np.array([0.5, 2.0]),
    )  # fmt: skip
    cam = kinect_camera((0.2, 0.0, 0.4))
    joy = JoyMapping(deadman_button=0, scale_linear_mps=0.3)
    path = tmp_path / "snapnav.yaml"
    dump_config(nav, camera=cam, joy=joy, path=path, root=StandIn)
    settings = read_config(path, root=StandIn)
    assert to_plain(settings.navigator) == to_plain(nav)
    assert settings.joy == joy
    assert settings.camera is not None
    assert settings.camera.to_dict() == cam.to_dict()
    camera, navigator = load_config(path, root=StandIn)
    assert camera is not None
    assert navigator.arbiter.limits.max_vx_mps == 0.3


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("varaint: dense", r"cfg.yaml: varaint: unknown key \(did you mean 'variant'\?\)"),
        ("homing: {gian: 2}", r"homing.gian: unknown key \(did you mean 'gain'\?\)"),
        (
            "arbiter: {limits: {max_vx_mp: 1}}",
            r"arbiter.limits.max_vx_mp: unknown key \(did you mean 'max_vx_mps'\?\)",
        ),
        ("zzz: 1", r"zzz: unknown key \(known keys: camera, variant, robot"),
        ("variant: dnse", r"variant: must be 'sparse' or 'dense', got 'dnse' \(did you mean"),
        ("homing: {count: many}", r"homing.count: expected an integer, got 'many'"),
        ("homing: {count: 2.5}", r"homing.count: expected an integer, got 2.5"),
        ("homing: {gain: fast}", r"homing.gain: expected a number, got 'fast'"),
        ("homing: {flag: 1}", r"homing.flag: expected true or false, got 1"),
        ("homing: {mode: slow}", r"homing.mode: must be 'fast' or 'careful', got 'slow'"),
        ("homing: {fallback_m: near}", r"homing.fallback_m: expected a number, got 'near'"),
        ("homing: {gain: -1}", r"homing: gain must be > 0, got -1.0"),
        ("homing: 3", r"homing: expected a mapping of Inner fields, got 3"),
        (
            "arbiter: {limits: {max_vx_mps: -1}}",
            r"arbiter.limits: LimitsConfig.max_vx_mps must be > 0",
        ),
        ("offsets: [1, 2, 3]", r"offsets: expected a list of 2 items, got 3"),
        ("names: [a, 2]", r"names\[1\]: expected a string, got 2"),
        ("weights: [1, x]", r"weights: expected a list of numbers"),
        ("params: [1]", r"params: expected a mapping, got \[1\]"),
        ("joy: {deadband: 2}", r"joy: deadband must be in \[0, 1\)"),
        ("joy: {deadman: 1}", r"joy.deadman: unknown key \(did you mean 'deadman_button'\?\)"),
        ("camera: {fx: 500}", r"camera.fy: missing required key"),
        ("camera: {fxx: 500}", r"camera.fxx: unknown key \(did you mean 'fx'\?\)"),
        (
            "camera: {fx: 1, fy: 1, cx: 0, cy: 0, width: 4, height: 4, depth: {min: 1}}",
            r"camera.depth.min: unknown key \(did you mean 'min_m'\?\)",
        ),
        (
            "camera: {fx: -1, fy: 1, cx: 0, cy: 0, width: 4, height: 4}",
            r"camera: focal lengths must be positive",
        ),
        ("camera: 3", r"camera: expected a mapping, a CameraInfo file path or null"),
        ("[1, 2]", r"cfg.yaml: must hold a mapping"),
    ],
)
def test_validation_errors_name_the_key_and_constraint(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse(text)


def test_int_accepted_for_float_and_optional_null() -> None:
    s = parse("homing: {gain: 2, fallback_m: null}\narbiter: {safety: {watchdog_s: 2}}")
    assert s.navigator.homing.gain == 2.0
    assert isinstance(s.navigator.homing.gain, float)
    assert s.navigator.homing.fallback_m is None
    assert s.navigator.arbiter.safety.watchdog_s == 2.0


def test_camera_forms(tmp_path: Path) -> None:
    info = tmp_path / "camera.yaml"
    info.write_text(
        "image_width: 640\nimage_height: 480\n"
        "camera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 510, 240, 0, 0, 1]}\n"
        "distortion_coefficients: {data: [0, 0, 0, 0, 0]}\ncamera_offset_m: [0.1, 0, 0.5]\n"
    )
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("camera: camera.yaml\n")
    cam = read_config(cfg, root=StandIn).camera
    assert cam is not None
    assert (cam.fx, cam.fy, cam.width) == (500.0, 510.0, 640)
    assert cam.r_RC.tolist() == [0.1, 0.0, 0.5]
    inline = parse(
        "camera:\n  width: 320\n  height: 240\n  K: [300, 0, 160, 0, 300, 120, 0, 0, 1]\n"
        "  camera_pitch_down_rad: 0.1\n  depth: {scale: 0.001, fallback_m: 5}\n"
    ).camera
    assert inline.cx == 160.0
    assert inline.depth.scale == 0.001
    assert inline.depth.fallback_m == 5.0
    assert not math.isclose(inline.T_robot_camera[2, 2], 0.0)  # pitched down
    cfg.write_text("camera: missing.yaml\n")
    with pytest.raises(ConfigError, match="camera: cannot read camera file"):
        read_config(cfg, root=StandIn)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read configuration file"):
        read_config(tmp_path / "nope.yaml", root=StandIn)
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_config(bad, root=StandIn)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert to_plain(read_config(empty, root=StandIn).navigator) == to_plain(StandIn())


def test_from_mapping_missing_required() -> None:
    @dataclass(frozen=True)
    class Needs:
        x: int

    with pytest.raises(ConfigError, match="missing required key"):
        from_mapping(Needs, {})
    assert from_mapping(Needs, {"x": 2}).x == 2


def test_field_docs_of_the_real_arbiter_config() -> None:
    from snapnav.core.arbiter.config import SafetyConfig

    docs = field_docs(SafetyConfig)
    assert docs["operator_timeout_s"].startswith("`operator_timeout_s = 0.5`")
    assert docs["watchdog_s"] == docs["watchdog_ramp_s"]  # one bullet documents both
    text = dump_config(root=StandIn)
    assert text.count("`watchdog_s = 1.0`") == 1  # written once, above the first field


def test_the_real_navigator_config_round_trips(tmp_path: Path) -> None:
    from snapnav.core.navigator import NavigatorConfig

    path = tmp_path / "snapnav.yaml"
    dump_config(path=path)
    camera, navigator = load_config(path)
    assert camera is None
    assert isinstance(navigator, NavigatorConfig)
    assert to_plain(navigator) == to_plain(NavigatorConfig())
    path.write_text("variant: sparse\nsupervisor: {sparse: {localization: {median_window: 4}}}\n")
    with pytest.raises(
        ConfigError, match=r"supervisor.sparse.localization: median_window must be odd"
    ):
        load_config(path)
    path.write_text("homing: {features: {type: orb, params: {nfeatures: 500}}}\nrobot: boat\n")
    _, nav = load_config(path)
    assert nav.homing.features.type == "orb"
    assert dict(nav.homing.features.params) == {"nfeatures": 500}
    assert nav.robot == "boat"


def test_examples_directory_config_is_valid() -> None:
    example = Path(__file__).resolve().parents[1] / "examples" / "snapnav.yaml"
    if not example.exists():
        pytest.skip("examples/snapnav.yaml not present")
    camera, navigator = load_config(example)
    assert camera is not None
    assert navigator.variant in ("sparse", "dense")
    from snapnav.io.camera_yaml import load_camera_yaml

    info = load_camera_yaml(example.parent / "camera.yaml")
    assert info.fx == 525.0
    assert info.depth.scale == 0.001
