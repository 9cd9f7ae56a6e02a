"""Localization from the magnitude curve (thesis 5.3, 8.1): median filter, best and second."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.localize import (
    LocalizationConfig,
    localize_magnitudes,
    median_filter,
    scatter_magnitudes,
)
from snapnav.errors import ConfigError, InputError


def valley(n: int, centre: int, depth: float, width: float, base: float = 1.5) -> np.ndarray:
    i = np.arange(n)
    return base - (base - depth) * np.exp(-(((i - centre) / width) ** 2))


def test_median_filtered_minimum_wins_over_outlier_spikes() -> None:
    # Thesis fig. 8.1: the true place is node 33; a few spurious low magnitudes sit near 230.
    rng = np.random.default_rng(1)
    curve = valley(250, 33, 0.3, 6.0) + rng.uniform(0, 0.1, 250)
    curve[[228, 231, 233]] = [0.05, 0.08, 0.04]
    raw_only = localize_magnitudes(curve, LocalizationConfig(median_window=1))
    assert raw_only.best is not None
    assert raw_only.best.index == 233
    r = localize_magnitudes(curve, LocalizationConfig(median_window=5))
    assert r.ok
    assert r.best is not None
    assert abs(r.best.index - 33) <= 2
    assert r.best.magnitude == pytest.approx(curve[r.best.index])  # a real, refined node


def test_two_well_separated_minima_are_best_and_second() -> None:
    # Thesis fig. 5.2: two look-alike places.
    curve = np.minimum(valley(200, 60, 0.2, 5.0), valley(200, 150, 0.3, 5.0))
    r = localize_magnitudes(curve, LocalizationConfig(median_window=5, min_separation_nodes=20))
    assert r.best is not None
    assert r.second is not None
    assert r.best.index == 60
    assert r.second.index == 150
    assert 0.5 < r.ambiguity < 1.0


def test_the_slope_of_the_best_valley_is_not_a_second_candidate() -> None:
    # One wide valley with a ripple: the ripple's small dips on the slope are local minima.
    i = np.arange(200)
    curve = valley(200, 100, 0.2, 30.0) + 0.02 * np.sin(i * 1.3)
    cfg = LocalizationConfig(median_window=1, min_separation_nodes=20, ridge_ratio=1.5)
    r = localize_magnitudes(curve, cfg)
    assert r.best is not None
    assert abs(r.best.index - 100) <= 2
    assert r.second is None
    # Without the ridge test, node separation alone accepts a dip on the slope.
    no_ridge = LocalizationConfig(median_window=1, min_separation_nodes=20, ridge_ratio=1.0)
    r2 = localize_magnitudes(curve, no_ridge)
    assert r2.second is not None
    assert abs(r2.second.index - 100) >= 20


def test_a_second_minimum_too_close_is_rejected_by_node_separation() -> None:
    curve = np.minimum(valley(100, 40, 0.2, 2.0), valley(100, 48, 0.25, 2.0))
    cfg = LocalizationConfig(median_window=1, min_separation_nodes=10, ridge_ratio=1.2)
    assert localize_magnitudes(curve, cfg).second is None
    cfg_near = LocalizationConfig(median_window=1, min_separation_nodes=5, ridge_ratio=1.2)
    second = localize_magnitudes(curve, cfg_near).second
    assert second is not None
    assert second.index == 48


def test_failed_homings_are_infinitely_far() -> None:
    curve = np.full(30, math.inf)
    curve[10:15] = [0.9, 0.5, 0.4, 0.6, 0.9]
    r = localize_magnitudes(curve, LocalizationConfig(median_window=3))
    assert r.ok
    assert r.best is not None
    assert r.best.index == 12
    assert np.isinf(r.filtered[:9]).all()


def test_every_homing_failed_is_no_localization() -> None:
    r = localize_magnitudes(np.full(10, math.inf))
    assert not r.ok
    assert r.best is None
    assert r.index is None
    assert "infinite" in r.reason


def test_nan_means_not_evaluated() -> None:
    r = localize_magnitudes([np.nan, 0.5, 0.2, 0.5, np.nan], LocalizationConfig(median_window=1))
    assert r.best is not None
    assert r.best.index == 2
    assert math.isinf(r.raw[0])


def test_max_magnitude_rejects_a_poor_best() -> None:
    r = localize_magnitudes([2.0, 1.5, 1.8], LocalizationConfig(median_window=1, max_magnitude=1.0))
    assert not r.ok
    assert r.best is not None
    assert r.best.index == 1
    assert r.index is None


def test_first_index_offsets_a_window() -> None:
    r = localize_magnitudes([1.0, 0.2, 1.0], LocalizationConfig(median_window=1), first_index=40)
    assert r.index == 41
    assert r.indices.tolist() == [40, 41, 42]


def test_median_filter_shrinks_at_the_ends_and_keeps_failures_conservative() -> None:
    assert median_filter([0.0, 1.0, 1.0, 1.0], 3).tolist() == [0.5, 1.0, 1.0, 1.0]
    assert median_filter([0.1, 5.0, 5.0, 5.0, 5.0], 5)[0] == 5.0  # an edge outlier is removed
    assert np.isinf(median_filter([0.1, math.inf, math.inf], 3)[1])
    with pytest.raises(InputError):
        median_filter([1.0, 2.0], 4)


def test_scatter_magnitudes_from_a_shortlist() -> None:
    curve = scatter_magnitudes(6, [1, 4], [0.3, 0.2])
    assert curve.tolist() == [math.inf, 0.3, math.inf, math.inf, 0.2, math.inf]
    with pytest.raises(InputError):
        scatter_magnitudes(3, [5], [0.1])


def test_negative_magnitudes_and_bad_configs_are_rejected() -> None:
    with pytest.raises(InputError):
        localize_magnitudes([0.1, -1.0])
    with pytest.raises(ConfigError):
        LocalizationConfig(median_window=4)
    with pytest.raises(ConfigError):
        LocalizationConfig(ridge_ratio=0.9)
