"""Offscreen RGB + depth rendering of a MuJoCo world from a pinhole camera pose.

One MuJoCo render pass per frame: ``mjr_render`` then ``mjr_readPixels`` reads colour and the depth
buffer together (``mujoco.Renderer`` renders twice for that). Shadows and reflections are off.

Depth conversion. The renderer reads depth with reversed Z
(``mjDEPTH_ZEROFAR``, as ``mujoco.Renderer`` does); a depth-buffer value b ∈ [0, 1] becomes the
metric depth along the optical axis (Z in camera frame C, as a Kinect reports it) by

    Z = d′ / (b + c′),   c′ = −½·c − ½,   d′ = −½·d,
    c = −(f + n)/(f − n),   d = −2·f·n/(f − n),

with n = ``znear``·extent and f = ``zfar``·extent the clipping planes of the model (``<map>`` and
``<statistic extent>``); this is the conversion ``mujoco.Renderer`` uses. Pixels that saw nothing
(the sky) come out at f.

Camera frames: snapnav's camera frame C is x right, y down, z forward; a MuJoCo camera looks along
its −z with y up, so R_world_mjcam = R_world_C · diag(1, −1, −1). The world must contain a mocap
body ``camera_rig`` holding a camera ``eye`` with identity orientation (``worlds.py`` builds that).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.errors import InputError, import_extra
from snapnav.sim._gl import select_backend

BACKEND = select_backend()

mujoco = import_extra("mujoco", "sim")  # after the GL backend is chosen

FloatArray = NDArray[np.float64]

#: Names the world builder uses for the camera rig.
RIG_BODY = "camera_rig"
EYE_CAMERA = "eye"

_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class RenderOutput:
    """One render: ``rgb`` (H×W×3 uint8, RGB order) and ``depth_m`` (H×W float32, Z in m)."""

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32]


def fovy_deg(camera: CameraModel) -> float:
    """MuJoCo's vertical field of view (degrees) of a centred pinhole camera: 2·atan(H/2 / fy)."""
    if not math.isclose(camera.fx, camera.fy, rel_tol=1e-6):
        raise InputError(f"the renderer needs square pixels, got fx={camera.fx}, fy={camera.fy}")
    for c, size, name in ((camera.cx, camera.width, "cx"), (camera.cy, camera.height, "cy")):
        if abs(c - (size - 1) / 2.0) > 0.51:
            raise InputError(
                f"the renderer needs a centred principal point, got {name}={c} for size {size}"
            )
    return math.degrees(2.0 * math.atan2(camera.height / 2.0, camera.fy))


def rotation_to_quat(R: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a 3×3 rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def depth_buffer_to_metres(buffer: NDArray[Any], near_m: float, far_m: float) -> FloatArray:
    """Metric Z (m) from MuJoCo's reversed-Z depth buffer values (any shape), see module docs."""
    zfar = np.float32(far_m)
    znear = np.float32(near_m)
    c = -(zfar + znear) / (zfar - znear)
    d = -(np.float32(2) * zfar * znear) / (zfar - znear)
    c = np.float32(-0.5) * c - np.float32(0.5)
    d = np.float32(-0.5) * d
    b = np.asarray(buffer, dtype=np.float64)
    out: FloatArray = float(d) / (b + float(c))
    return out


class WorldRenderer:
    """Renders a compiled MuJoCo model from a camera pose, offscreen.

    >>> # r = WorldRenderer(model, kinect_camera()); out = r.render(T_world_camera)
    >>> # out.rgb.shape, out.depth_m.shape  ->  (480, 640, 3), (480, 640)

    ``T_world_camera`` (4×4) maps camera-frame C points into the world. Not thread-safe; one
    renderer per thread. Use as a context manager or call :meth:`close`.
    """

    def __init__(self, model: Any, camera: CameraModel, max_geom: int = 4000) -> None:
        self.camera = camera
        self.model = model
        self.data = mujoco.MjData(model)
        self._rig = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, RIG_BODY)
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, EYE_CAMERA)
        if self._rig < 0 or cam_id < 0 or model.body_mocapid[self._rig] < 0:
            raise InputError(
                f"the world needs a mocap body {RIG_BODY!r} with a camera {EYE_CAMERA!r}"
            )
        self._mocap = int(model.body_mocapid[self._rig])
        model.cam_fovy[cam_id] = fovy_deg(camera)
        w, h = camera.width, camera.height
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), w)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), h)
        self.near_m = float(model.vis.map.znear * model.stat.extent)
        self.far_m = float(model.vis.map.zfar * model.stat.extent)
        self._gl = mujoco.GLContext(w, h)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam_id
        self._ctx: Any = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        # Reversed Z (far = 0): float depth keeps its precision far away (the harbor's shore).
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), dtype=np.uint8)
        self._depth = np.empty((h, w), dtype=np.float32)

    def set_camera_pose(self, T_world_camera: FloatArray) -> None:
        """Move the camera rig to ``T_world_camera`` (4×4, camera frame C)."""
        T = np.asarray(T_world_camera, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError(f"T_world_camera must be a finite 4×4 matrix, got shape {T.shape}")
        self.data.mocap_pos[self._mocap] = T[:3, 3]
        self.data.mocap_quat[self._mocap] = rotation_to_quat(T[:3, :3] @ _FLIP_YZ)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def set_body(self, name: str, position: Sequence[float], yaw_rad: float = 0.0) -> None:
        """Place the mocap body ``name`` (e.g. a walking person, :func:`worlds.with_mocap_box`)
        at ``position`` (x, y, z of its origin) turned by ``yaw_rad`` about z; seen from the
        next :meth:`render` on."""
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body < 0 or self.model.body_mocapid[body] < 0:
            raise InputError(f"the world has no mocap body {name!r}")
        mocap = int(self.model.body_mocapid[body])
        self.data.mocap_pos[mocap] = np.asarray(position, dtype=np.float64).reshape(3)
        half = 0.5 * float(yaw_rad)
        self.data.mocap_quat[mocap] = (math.cos(half), 0.0, 0.0, math.sin(half))

    def render(self, T_world_camera: FloatArray) -> RenderOutput:
        """RGB (H×W×3 uint8) and depth Z (H×W float32 metres; ``far_m`` where nothing was hit)."""
        if self._ctx is None:
            raise RuntimeError("render called after close")
        self.set_camera_pose(T_world_camera)
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model, self.data, self._opt, self._pert, self._cam,
            mujoco.mjtCatBit.mjCAT_ALL, self._scene,
        )  # fmt: skip
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._ctx)
        depth = depth_buffer_to_metres(self._depth[::-1], self.near_m, self.far_m)
        return RenderOutput(
            rgb=np.ascontiguousarray(self._rgb[::-1]), depth_m=depth.astype(np.float32)
        )

    def close(self) -> None:
        """Free the OpenGL context (idempotent)."""
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None
            self._gl.free()

    def __enter__(self) -> WorldRenderer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:  # noqa: SIM105 - no module globals: at interpreter exit they may be None already
            self.close()
        except Exception:
            pass


def compile_world(world: Any) -> Any:
    """Compile a :class:`snapnav.sim.worlds.World` into a ``mujoco.MjModel``."""
    return mujoco.MjModel.from_xml_string(world.xml, dict(world.assets))


def render_views(world: Any, camera: CameraModel, T_world_cameras: list[FloatArray]) -> list[Any]:
    """Clean RGB renders (H×W×3 uint8) of ``world`` from several camera poses (for docs)."""
    with WorldRenderer(compile_world(world), camera) as r:
        return [r.render(T).rgb for T in T_world_cameras]
