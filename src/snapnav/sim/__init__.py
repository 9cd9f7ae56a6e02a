"""The simulator edge: MuJoCo worlds, an RGB-D sensor model, robot dynamics and a scenario runner.

Modules (import what you need; :mod:`snapnav.sim.render` imports MuJoCo and picks the offscreen
OpenGL backend, everything else is plain NumPy/OpenCV):

- :mod:`~snapnav.sim.worlds` — the scenes as generated MJCF (``office``, ``twin_walls``,
  ``harbor``, ``mini``); :mod:`~snapnav.sim.textures` — photo textures from scikit-image.
- :mod:`~snapnav.sim.render` — offscreen RGB + metric depth rendering (EGL, OSMesa fallback).
- :mod:`~snapnav.sim.sensors` — the Kinect-like sensor: depth range and noise, exposure, blur.
- :mod:`~snapnav.sim.dynamics` — differential drive and catamaran models.
- :mod:`~snapnav.sim.operator` — scripted joystick commands for teaching.
- :mod:`~snapnav.sim.metrics` — ground-truth metrics (pure functions).
- :mod:`~snapnav.sim.runner`, :mod:`~snapnav.sim.scenarios` — teach and repeat in closed loop.

The core never imports this package.
"""
