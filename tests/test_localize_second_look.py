"""The second look: when no shortlisted node scores, the next places' peaks are homed to too."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from snapnav.core.homing import HomingResult
from snapnav.core.localize import LocalizationConfig, localize_places
from snapnav.core.localize.place_index import PlaceIndexConfig, Shortlist
from snapnav.core.localize.search import homing_curves, place_score
from synthetic_world import homing_ok, tiny_view

N = 400
TRUE = 300  # ranks beyond the shortlist


class Index:
    """A place index stub: the shortlist's places are look-alikes, the true one comes later."""

    def __init__(self, config: PlaceIndexConfig) -> None:
        self.config = config

    def shortlist(self, view: Any, k: int | None = None, more: int = 0) -> Shortlist:
        top = np.array([20, 60, 100, 140, 180, 220])
        verify = np.unique((top[:, None] + np.arange(-6, 7)[None, :]).ravel())
        rest = np.array([250, TRUE, 350])[:more]
        return Shortlist(top, np.ones(top.size), verify, rest)


class Homer:
    """Homing by node: near ``TRUE`` a real (if weak, another light) match, elsewhere a few
    chance inliers; counts the homings."""

    def __init__(self, inliers_at_true: int) -> None:
        self.calls: list[int] = []
        self.inliers_at_true = inliers_at_true

    def home(self, current: Any, target: Any) -> HomingResult:
        i = int(target.stamp)
        self.calls.append(i)
        near = abs(i - TRUE)
        inliers = max(self.inliers_at_true - 2 * near, 0) if near <= 8 else 4
        r = homing_ok(0.05 + 0.02 * near if near <= 8 else 1.5)
        return dataclasses.replace(r, n_inliers=inliers, n_current_features=500,
                                   n_target_features=500)  # fmt: skip


def run(inliers_at_true: int, second_look: int) -> tuple[Any, Homer]:
    views = [dataclasses.replace(tiny_view(), stamp=float(i)) for i in range(N)]
    homer = Homer(inliers_at_true)
    index = Index(PlaceIndexConfig(second_look=second_look))
    cfg = LocalizationConfig()
    curves = homing_curves(homer, tiny_view(), views.__getitem__, 0, N, cfg, lambda: index)
    return localize_places(*curves, cfg), homer


def test_a_weak_look_homes_the_next_places_and_finds_the_true_one() -> None:
    assert (
        place_score(Homer(20).home(tiny_view(), dataclasses.replace(tiny_view(), stamp=300.0)))
        < 0.05
    )
    found, homer = run(inliers_at_true=20, second_look=3)
    assert found.ok
    assert found.best is not None
    assert abs(found.best.index - TRUE) <= 2
    assert TRUE in homer.calls
    off, _ = run(inliers_at_true=20, second_look=0)  # without it the place is never seen
    assert off.best is None or abs(off.best.index - TRUE) > 20


def test_a_good_look_takes_no_second_one() -> None:
    _found, homer = run(inliers_at_true=20, second_look=3)
    n_weak = len(homer.calls)

    # a shortlist whose place scores well: the same stub with a strong match at node 20
    class Strong(Homer):
        def home(self, current: Any, target: Any) -> HomingResult:
            r = super().home(current, target)
            if int(target.stamp) == 20:
                return dataclasses.replace(r, n_inliers=100, magnitude=0.05)
            return r

    views = [dataclasses.replace(tiny_view(), stamp=float(i)) for i in range(N)]
    strong = Strong(20)
    cfg = LocalizationConfig()
    homing_curves(strong, tiny_view(), views.__getitem__, 0, N, cfg,
                  lambda: Index(PlaceIndexConfig(second_look=3)))  # fmt: skip
    assert TRUE not in strong.calls
    assert 250 not in strong.calls
    assert len(strong.calls) < n_weak
