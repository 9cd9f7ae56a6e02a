"""Localization along a taught path (thesis 5.3, 8.1): the magnitude curve and its candidates
(:mod:`.curve`), the one search loop (:mod:`.search`), the bag-of-words shortlist
(:mod:`.place_index`)."""

from snapnav.core.localize.config import LocalizationConfig
from snapnav.core.localize.curve import (
    Candidate,
    LocalizationResult,
    localize_magnitudes,
    median_filter,
    scatter_magnitudes,
)

__all__ = [
    "Candidate",
    "LocalizationConfig",
    "LocalizationResult",
    "localize_magnitudes",
    "median_filter",
    "scatter_magnitudes",
]
