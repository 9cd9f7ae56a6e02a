"""``PathMap``: a taught path on disk, one SQLite file per path (an edge: it reads, writes files).

A map holds two tables (the full description, with every encoding, is in ``docs/pathmap.md``):

- ``meta`` (key → JSON text): format name and version, camera model, feature type and
  parameters, variant, robot type, creation time, name, extras and a CRC-32 over all of them.
- ``nodes``: one row per node, committed as it is recorded (thesis ch. 5: features, not images):
  index, stamp, recorded command (six REAL columns), keypoints, descriptors, per-keypoint depth
  and an optional PNG thumbnail. Arrays are little-endian BLOBs of known dtype and count; each
  row carries a CRC-32 so that flipped bytes are reported instead of returned.

Precision: descriptors, stamps and commands are exact; keypoint positions are fixed-point with
at most 2⁻⁽ᵏ⁺¹⁾ px error (≤ 0.008 px for a 640×480 image), depth, size and response are float16
(relative error ≤ 2⁻¹¹), angles are 16-bit (≤ 0.003°). 500 BRISK features cost about 38.9 KB.

Crash safety: writers use WAL with ``synchronous=FULL`` (one fsync of the log per committed
node), so a node whose :meth:`PathMap.append` returned survives SIGKILL and power loss. A clean
:meth:`PathMap.close` folds the log back into the one file (rollback-journal mode), so a finished
map is a single self-contained file that opens anywhere, even on read-only media. Readers open
with SQLite's ``mode=ro`` and can never modify a map.

The package's modules: :mod:`~snapnav.io.pathmap.schema` (the format: version, tables,
metadata, header checks), :mod:`~snapnav.io.pathmap.codec` (one node's row),
:mod:`~snapnav.io.pathmap.store` (the :class:`PathMap` class) and
:mod:`~snapnav.io.pathmap.publish` (writing a whole map atomically).

>>> import tempfile, os, numpy as np
>>> from snapnav import View, kinect_camera
>>> from snapnav.core.path import MapMetadata
>>> file = os.path.join(tempfile.mkdtemp(), "demo.snapmap")
>>> with PathMap.create(file, MapMetadata(camera=kinect_camera(), name="demo")) as m:
...     m.append(View.empty("brisk", 640, 480), stamp=0.0, command_twist=[0.2, 0, 0, 0, 0, 0.1])
0
>>> with PathMap.open(file) as m:
...     len(m), m.metadata.name, m.command(0)[[0, 5]].tolist()
(1, 'demo', [0.2, 0.1])
"""

from snapnav.errors import MapExistsError, MapNotFoundError
from snapnav.io.pathmap.schema import APPLICATION_ID, FORMAT_NAME, FORMAT_VERSION
from snapnav.io.pathmap.store import PathMap

__all__ = [
    "APPLICATION_ID",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MapExistsError",
    "MapNotFoundError",
    "PathMap",
]
