"""The pure core: camera, features, matching, visual homing, localization, supervisor, arbiter and
the :class:`~snapnav.core.navigator.Navigator` that wires them.

Nothing here reads a clock, a file, an environment variable or a global, or prints; time is passed
in. The core imports nothing outside ``snapnav.core`` but :mod:`snapnav.errors` (an import contract
checked in CI, ``docs/architecture.md``).
"""
