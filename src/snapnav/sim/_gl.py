"""Choose MuJoCo's offscreen OpenGL backend before :mod:`mujoco` is imported.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and PyOpenGL fixes its platform at its
own first import; the choice cannot be changed later in the same process. So this module decides
once, before the import, and only inside the simulator edge:

1. ``MUJOCO_GL`` already set (by the user or CI): respected as it is.
2. Otherwise EGL if ``libEGL`` loads and lists at least one device (Mesa's software device counts),
   which is what ``mujoco.egl`` itself needs.
3. Otherwise OSMesa if ``libOSMesa`` loads.

Debian packages: ``libegl1 libegl-mesa0 libgl1-mesa-dri`` (EGL) or ``libosmesa6`` (OSMesa).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

from snapnav.errors import SnapnavError


class RenderBackendError(SnapnavError, RuntimeError):
    """No offscreen OpenGL backend is available for MuJoCo."""


def _egl_has_device() -> bool:
    """True if libEGL loads and ``eglQueryDevicesEXT`` reports at least one device."""
    try:
        egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    except OSError:
        return False
    get_proc = egl.eglGetProcAddress
    get_proc.restype = ctypes.c_void_p
    get_proc.argtypes = [ctypes.c_char_p]
    addr = get_proc(b"eglQueryDevicesEXT")
    if not addr:
        return False
    proto = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)
    )
    query = proto(addr)
    devices = (ctypes.c_void_p * 8)()
    n = ctypes.c_int(0)
    return bool(query(8, devices, ctypes.byref(n))) and n.value > 0


def _osmesa_loads() -> bool:
    name = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
    try:
        ctypes.CDLL(name)
    except OSError:
        return False
    return True


def select_backend() -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) if unset and return the backend in use."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not chosen:
        if _egl_has_device():
            chosen = "egl"
        elif _osmesa_loads():
            chosen = "osmesa"
        else:
            raise RenderBackendError(
                "no offscreen OpenGL for MuJoCo: install Debian's libegl1 libegl-mesa0 "
                "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa), or set MUJOCO_GL"
            )
        os.environ["MUJOCO_GL"] = chosen
    if chosen in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    return chosen
