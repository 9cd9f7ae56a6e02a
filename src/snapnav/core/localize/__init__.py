"""Localization along a taught path (thesis 5.3, 8.1): the magnitude and place-score curves and
their candidates (:mod:`.curve`), the belief over the nodes along the sequence (:mod:`.belief`),
the one search loop (:mod:`.search`), the bag-of-words shortlist (:mod:`.place_index`)."""

from snapnav.core.localize.belief import NodeBelief, StartEvidence
from snapnav.core.localize.config import BeliefConfig, LocalizationConfig
from snapnav.core.localize.curve import (
    Candidate,
    LocalizationResult,
    along_path_node,
    filtered_scores,
    localize_magnitudes,
    localize_places,
    median_filter,
    scatter_magnitudes,
)

__all__ = [
    "BeliefConfig",
    "Candidate",
    "LocalizationConfig",
    "LocalizationResult",
    "NodeBelief",
    "StartEvidence",
    "along_path_node",
    "filtered_scores",
    "localize_magnitudes",
    "localize_places",
    "median_filter",
    "scatter_magnitudes",
]
