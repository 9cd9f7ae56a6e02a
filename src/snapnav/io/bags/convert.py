"""Bag conversion ROS 2 ↔ ROS 1 with the destination's own message definitions.

``rosbags-convert`` without ``--dst-typestore`` writes a ROS 2 bag's messages into a ROS 1 bag
with the *ROS 2* definitions: ``sensor_msgs/CameraInfo`` then carries an MD5 sum (``b5aff0…``,
lower-case ``d``/``k``/``r``/``p``) that ROS 1 subscribers refuse, so a node never receives its
camera info from ``rosbag play``. :func:`convert_bag` converts with the destination typestore —
ROS 1 Noetic for a ``.bag`` destination, ROS 2 Humble otherwise — so every message is migrated
field by field (``d`` → ``D``, …) and carries the MD5 sums ``rosbag play`` and rospy expect.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from snapnav.errors import BagError, import_extra


def convert_bag(src: str | Path, dst: str | Path, topics: Sequence[str] = ()) -> Path:
    """Convert the bag ``src`` (ROS 1 ``.bag`` or ROS 2 directory) to ``dst``: a ROS 1 bag when
    ``dst`` ends in ``.bag``, else a ROS 2 sqlite3 bag. ``topics`` limits the conversion to those
    topics (all when empty). Raises :class:`BagError` if ``dst`` exists or conversion fails."""
    import_extra("rosbags", "bags")
    from rosbags.convert.converter import ConverterError, convert
    from rosbags.typesys import Stores, get_typestore

    src_path, dst_path = Path(src), Path(dst)
    if dst_path.exists():
        raise BagError(f"{dst_path} exists already; a bag is never overwritten")
    if not src_path.exists():
        raise BagError(f"no bag at {src_path}")
    store = Stores.ROS1_NOETIC if dst_path.suffix == ".bag" else Stores.ROS2_HUMBLE
    try:
        convert(
            [src_path], dst_path, "sqlite3", 9, None, "file", None, get_typestore(store),
            [], list(topics), [], [],
        )  # fmt: skip
    except ConverterError as exc:
        raise BagError(f"cannot convert {src_path} to {dst_path}: {exc}") from exc
    return dst_path
