"""A contact sheet: a grid of node thumbnails with each node's index under its picture.

Drawn with matplotlib's Agg canvas directly (no pyplot, no global backend switch), so it works
headless and in threads.

>>> import numpy as np, tempfile, os
>>> thumbs = [(i, np.full((6, 8), 20 * i, np.uint8)) for i in range(5)]
>>> out = write_contact_sheet(thumbs, os.path.join(tempfile.mkdtemp(), "sheet.png"))
>>> out.read_bytes()[:4] == b"\\x89PNG"
True
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError

__all__ = ["evenly_spaced", "write_contact_sheet"]


def evenly_spaced(indices: Sequence[int], max_count: int) -> list[int]:
    """At most ``max_count`` of ``indices``, evenly spread, always keeping the first and last.

    >>> evenly_spaced(list(range(10)), 4)
    [0, 3, 6, 9]
    """
    if max_count < 1:
        raise InputError(f"max_count must be at least 1, got {max_count}")
    if len(indices) <= max_count:
        return list(indices)
    if max_count == 1:
        return [indices[0]]
    picks = np.rint(np.linspace(0, len(indices) - 1, max_count)).astype(int)
    return [indices[int(k)] for k in picks]


def _as_rgb(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """H×W grey, or H×W×3/4 in OpenCV's BGR(A) order, as H×W×3 RGB."""
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        return np.ascontiguousarray(image[:, :, 2::-1])
    raise InputError(f"thumbnail must be H×W or H×W×3/4, got shape {image.shape}")


def write_contact_sheet(
    thumbnails: Sequence[tuple[int, NDArray[np.uint8]]],
    out: str | os.PathLike[str],
    *,
    columns: int | None = None,
    title: str = "",
    tile_inches: float = 1.3,
    dpi: int = 110,
) -> Path:
    """Write a PNG grid of ``(node index, thumbnail)`` pairs, the index under each thumbnail.

    ``thumbnails`` are uint8 H×W grey or H×W×3 BGR images (as stored in a path map); pick them
    with :func:`evenly_spaced` when there are many. ``columns`` defaults to a near-square grid.
    Returns the written path.
    """
    if not thumbnails:
        raise InputError("a contact sheet needs at least one thumbnail")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(thumbnails)
    cols = columns or max(1, math.ceil(math.sqrt(n * 4 / 3)))
    rows = math.ceil(n / cols)
    head = 0.4 if title else 0.0
    fig = Figure(figsize=(cols * tile_inches, rows * tile_inches + head), dpi=dpi)
    FigureCanvasAgg(fig)
    if title:
        fig.suptitle(title, fontsize=9)
    for k, (index, image) in enumerate(thumbnails):
        ax = fig.add_subplot(rows, cols, k + 1)
        ax.imshow(_as_rgb(np.asarray(image, dtype=np.uint8)), interpolation="nearest")
        ax.set_axis_off()
        ax.text(0.5, -0.04, str(index), transform=ax.transAxes, ha="center", va="top", fontsize=7)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.03, top=1 - head / fig.get_figheight(),
                        wspace=0.05, hspace=0.25)  # fmt: skip
    path = Path(out)
    fig.savefig(path, format="png")
    return path
