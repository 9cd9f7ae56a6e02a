"""One YAML configuration file for the CLI, the ROS nodes and the Python API (an edge: it reads
files).

The file holds the camera, the navigator's options (variant, robot, homing with its features,
supervisor thresholds, arbiter constants) and the joystick mapping::

    camera:            # optional: null means "from the CameraInfo topic / the bag"
      fx: 525.0
      ...
    variant: dense     # every field of NavigatorConfig, at the top level
    robot: diff_drive
    homing: {...}      # HomingConfig fields
    supervisor: {...}
    arbiter: {...}
    joy: {...}         # snapnav.io.messages.JoyMapping

It is validated on load against the frozen config dataclasses themselves, so a field added to
any config class is configurable, documented in ``snapnav config --default`` and checked without
touching this package. Errors are :class:`snapnav.errors.ConfigError` naming the file, the key
path and the constraint::

    snapnav.yaml: arbiter.max_linaer_mps: unknown key (did you mean 'max_linear_mps'?)
    snapnav.yaml: homing.ransac_iterations: expected an integer, got 'many'

The modules:

- :mod:`~snapnav.config.schema` — typed YAML ↔ frozen dataclasses (a strict cattrs converter);
- :mod:`~snapnav.config.settings` — the whole file: :class:`Settings`, :func:`read_config`, …;
- :mod:`~snapnav.config.dump` — the commented default file (:func:`dump_config`).

The camera section is parsed by :mod:`snapnav.io.camera_yaml`. Nothing in the core imports this
package.
"""

from snapnav.config.dump import dump_config, field_docs
from snapnav.config.schema import from_mapping, to_plain
from snapnav.config.settings import (
    Settings,
    load_config,
    map_metadata,
    parse_config,
    read_config,
)

__all__ = [
    "Settings",
    "dump_config",
    "field_docs",
    "from_mapping",
    "load_config",
    "map_metadata",
    "parse_config",
    "read_config",
    "to_plain",
]
