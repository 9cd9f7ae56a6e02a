"""Options of a localization (thesis 5.3, 8.1): the median filter, the candidates, the limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

from snapnav.errors import ConfigError


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ConfigError(f"{name} must be a non-negative finite number, got {value!r}")


@dataclass(frozen=True)
class LocalizationConfig:
    """How the curve of magnitudes to every node is read (thesis 5.3, 8.1).

    Attributes:
        median_window: width (odd, ≥ 1; 1 disables) of the median filter run over the curve
            before taking minima, so that a few spurious low magnitudes (thesis fig. 8.1) do not
            win. Failed homings are +∞ and stay +∞ unless most of a window is finite.
        min_separation_nodes: the second candidate must be at least this many nodes from the
            best (0 disables the test).
        ridge_ratio: the filtered curve between the two candidates must rise to at least
            ``ridge_ratio ×`` the larger of their filtered magnitudes: a separate valley, not the
            slope of the best one (1.0 disables the test).
        refine_radius: after the filtered minimum is found, the raw minimum within ± this many
            nodes is reported (None: half the median window).
        max_magnitude: a best candidate whose filtered magnitude exceeds this is no localization
            (``inf`` accepts any finite one).
    """

    median_window: int = 5
    min_separation_nodes: int = 20
    ridge_ratio: float = 1.5
    refine_radius: int | None = None
    max_magnitude: float = math.inf

    def __post_init__(self) -> None:
        if self.median_window < 1 or self.median_window % 2 == 0:
            raise ConfigError(f"median_window must be odd and ≥ 1, got {self.median_window}")
        if self.min_separation_nodes < 0:
            raise ConfigError(f"min_separation_nodes must be ≥ 0, got {self.min_separation_nodes}")
        if not (math.isfinite(self.ridge_ratio) and self.ridge_ratio >= 1.0):
            raise ConfigError(f"ridge_ratio must be finite and ≥ 1.0, got {self.ridge_ratio}")
        if self.refine_radius is not None and self.refine_radius < 0:
            raise ConfigError(f"refine_radius must be ≥ 0 or None, got {self.refine_radius}")
        if not self.max_magnitude > 0.0:
            raise ConfigError(f"max_magnitude must be positive, got {self.max_magnitude}")

    @property
    def radius(self) -> int:
        """The refinement radius in nodes."""
        return self.median_window // 2 if self.refine_radius is None else self.refine_radius
