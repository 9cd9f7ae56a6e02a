"""``snapnav home``: output, the matches picture, camera and depth files, one-line errors."""

from __future__ import annotations

import gzip
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from numpy.typing import NDArray
from typer.testing import CliRunner

from snapnav.cli import _register_all, app
from snapnav.cli.home import camera_from_size
from snapnav.errors import DepthError, ImageError
from snapnav.io.images import read_depth, read_image

W, H = 320, 240


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    _register_all()
    return CliRunner()


def _texture(seed: int = 0) -> NDArray[np.uint8]:
    rng = np.random.default_rng(seed)
    img = np.full((H + 40, W + 40), 128, np.uint8)
    for _ in range(150):
        x, y = (int(v) for v in rng.integers(0, [W + 40, H + 40]))
        c = int(rng.integers(0, 256))
        if rng.random() < 0.5:
            w, h = (int(v) for v in rng.integers(6, 40, 2))
            cv2.rectangle(img, (x, y), (x + w, y + h), c, -1)
        else:
            cv2.circle(img, (x, y), int(rng.integers(4, 20)), c, -1)
    return img


@pytest.fixture
def pair(tmp_path: Path) -> tuple[Path, Path]:
    """Two crops of one texture, the second shifted 6 px right and 4 px down."""
    big = _texture()
    a, b = tmp_path / "current.png", tmp_path / "target.png"
    cv2.imwrite(str(a), cv2.cvtColor(big[20 : 20 + H, 20 : 20 + W], cv2.COLOR_GRAY2BGR))
    cv2.imwrite(str(b), big[24 : 24 + H, 26 : 26 + W])
    return a, b


def test_home_prints_twists_and_writes_picture(
    runner: CliRunner, pair: tuple[Path, Path], tmp_path: Path
) -> None:
    out = tmp_path / "matches.png"
    result = runner.invoke(app, ["home", str(pair[0]), str(pair[1]), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "robot" in result.output
    assert "camera" in result.output
    assert "magnitude" in result.output
    assert "assumed fx = fy = 277.1 px" in result.output
    assert "inliers" in result.output
    picture = cv2.imread(str(out))
    assert picture is not None
    assert picture.shape == (H, 2 * W, 3)


def test_home_with_camera_depth_and_orb(
    runner: CliRunner, pair: tuple[Path, Path], tmp_path: Path
) -> None:
    cam_file = tmp_path / "camera.yaml"
    cam_file.write_text(
        yaml.safe_dump({
            "image_width": W, "image_height": H,
            "camera_matrix": {"rows": 3, "cols": 3,
                              "data": [250.0, 0, 159.5, 0, 250.0, 119.5, 0, 0, 1]},
            "depth": {"min_m": 0.5, "max_m": 4.0, "fallback_m": 3.0, "scale": 0.001},
        })
    )  # fmt: skip
    depth = tmp_path / "depth.png"
    cv2.imwrite(str(depth), np.full((H, W), 1500, np.uint16))
    result = runner.invoke(
        app,
        ["home", str(pair[0]), str(pair[1]), "--camera", str(cam_file),
         "--depth-current", str(depth), "--features", "orb"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "fx 250.0" in result.output
    assert "fallback depth: 0% of inliers" in result.output


def test_missing_file_is_one_line_and_exit_2(runner: CliRunner, pair: tuple[Path, Path]) -> None:
    result = runner.invoke(app, ["home", str(pair[0]), "/nonexistent/target.png"])
    assert result.exit_code == 2
    assert "does not exist" in result.output
    assert len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.write_text("not an image"), "OpenCV can decode"),
        (lambda p: p.write_bytes(b""), "empty"),
    ],
)
def test_unreadable_images_exit_2(
    runner: CliRunner, pair: tuple[Path, Path], tmp_path: Path, make: object, message: str
) -> None:
    bad = tmp_path / "bad.png"
    make(bad)  # type: ignore[operator]
    result = runner.invoke(app, ["home", str(bad), str(pair[1])])
    assert result.exit_code == 2
    assert message in result.output


def test_size_mismatch_and_bad_depth_exit_2(
    runner: CliRunner, pair: tuple[Path, Path], tmp_path: Path
) -> None:
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), _texture()[:100, :100])
    result = runner.invoke(app, ["home", str(small), str(pair[1])])
    assert result.exit_code == 2
    assert "differ in size" in result.output
    depth = tmp_path / "depth.npy"
    np.save(depth, np.ones((10, 10), np.float32))
    result = runner.invoke(app, ["home", str(pair[0]), str(pair[1]), "--depth-current", str(depth)])
    assert result.exit_code == 2
    assert "depth image has shape" in result.output


def test_unknown_features_exit_2(runner: CliRunner, pair: tuple[Path, Path]) -> None:
    result = runner.invoke(app, ["home", str(pair[0]), str(pair[1]), "--features", "surf"])
    assert result.exit_code == 2
    assert "unknown feature type" in result.output


def test_homing_failure_exits_1_with_reason(runner: CliRunner, tmp_path: Path) -> None:
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((H, W), np.uint8))
    result = runner.invoke(app, ["home", str(black), str(black), "--out", str(tmp_path / "m.png")])
    assert result.exit_code == 1
    assert "TOO_FEW_FEATURES" in result.output
    assert (tmp_path / "m.png").is_file()


def test_readers_handle_gzip_and_npy(tmp_path: Path) -> None:
    img = _texture()[:H, :W]
    ok, buf = cv2.imencode(".png", img)
    assert ok
    gz = tmp_path / "img.png.gz"
    gz.write_bytes(gzip.compress(buf.tobytes()))
    np.testing.assert_array_equal(read_image(gz, grey=True), img)
    assert read_image(gz).shape == (H, W, 3)
    d = tmp_path / "d.npy"
    np.save(d, np.full((H, W), 2.0, np.float32))
    assert read_depth(d).dtype == np.float32
    np.save(d, np.ones((H, W, 3), np.float32))
    with pytest.raises(DepthError, match="one channel"):
        read_depth(d)
    with pytest.raises(ImageError, match="directory"):
        read_image(tmp_path)


def test_camera_from_size_is_60_degrees() -> None:
    cam = camera_from_size(640, 480)
    assert np.degrees(cam.horizontal_fov_rad) == pytest.approx(60.0)
    assert (cam.cx, cam.cy) == (319.5, 239.5)
