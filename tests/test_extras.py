"""A robot needs no MuJoCo: the core, the path map and the configuration work with every optional
dependency missing, and a feature that needs one names its extra."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

#: Makes the optional modules unimportable, as on a machine with only ``pip install snapnav``.
BLOCK = textwrap.dedent(
    """
    import sys
    OPTIONAL = ("mujoco", "faiss", "rosbags", "matplotlib", "skimage", "rospy", "rclpy")

    class Blocker:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in OPTIONAL:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, Blocker())
    """
)


def _run(body: str) -> subprocess.CompletedProcess[str]:
    code = BLOCK + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_teach_a_map_repeat_and_read_config_without_any_extra(
    tmp_path: pytest.TempPathFactory,
) -> None:
    run = _run(
        f"""
        import numpy as np, cv2
        import snapnav
        from snapnav.config import dump_config, read_config
        cam = snapnav.CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
        rng = np.random.default_rng(0)
        world = (rng.random((480, 1200)) * 255).astype(np.uint8)
        world = cv2.GaussianBlur(world, (0, 0), 2.0)
        frames = [np.ascontiguousarray(world[:, 8 * k : 8 * k + 640]) for k in range(12)]
        nav = snapnav.Navigator(cam, snapnav.NavigatorConfig(variant="dense"))
        meta = snapnav.MapMetadata(camera=cam)
        with snapnav.PathMap.create(r"{tmp_path}/m.snapmap", meta) as store:
            nav.start_teach(store)
            for k, img in enumerate(frames):
                nav.teach_step(snapnav.Frame(img, 0.1 * (k + 1)), [0.2, 0, 0, 0, 0, 0])
            n = nav.stop_teach()
        path = snapnav.PathMap.open(r"{tmp_path}/m.snapmap")
        nav.start_repeat(path, localize=False)
        step = nav.step(snapnav.Frame(frames[0], 10.0))
        (open(r"{tmp_path}/c.yaml", "w")).write(dump_config())
        read_config(r"{tmp_path}/c.yaml")
        assert "mujoco" not in sys.modules and "faiss" not in sys.modules
        print("nodes", n, "ok", step.homing is not None and step.homing.ok)
        """
    )
    assert run.returncode == 0, run.stderr
    assert "nodes 12 ok True" in run.stdout


@pytest.mark.parametrize(
    ("body", "extra"),
    [
        ("import snapnav.sim.render", "sim"),
        ("import snapnav.report.plots", "report"),
        ("from snapnav.io.bags import RunReader\nRunReader('x.bag').open()", "bags"),
        (
            "import numpy as np\n"
            "import snapnav\n"
            "from snapnav.core.localize.place_index import PlaceIndex\n"
            "img = (np.random.default_rng(0).random((240, 320)) * 255).astype(np.uint8)\n"
            "cam = snapnav.CameraModel(fx=262.5, fy=262.5, cx=159.5, cy=119.5,"
            " width=320, height=240)\n"
            "PlaceIndex.build([snapnav.VisualHoming(cam).describe(img)])",
            "index",
        ),
    ],
)
def test_a_missing_extra_is_one_clear_error(body: str, extra: str) -> None:
    run = _run(
        "from snapnav.errors import MissingExtraError\n"
        "try:\n" + textwrap.indent(body, "    ") + "\n"
        "except MissingExtraError as exc:\n"
        "    print('MISSING:', exc)\n"
    )
    assert run.returncode == 0, run.stderr
    assert f"pip install 'snapnav[{extra}]'" in run.stdout
