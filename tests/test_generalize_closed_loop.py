"""Closed loop in worlds nobody tuned to: procedural corridors and halls whose textures repeat,
at the reference condition of ``bench/generalize.py --fixed`` (10 Hz camera, 0.15 s motor lag,
3 % wheel slip, taught at 0.35 m/s), repeated with the default navigator from the hardest starts
of the benchmark (0.3 m beside the path, 10° turned) and judged on the simulator's ground truth.

Short routes at 320×240 keep the cost to seconds per run; the full distribution over 20 worlds ×
5 starts is the benchmark's (README, *Worlds nobody tuned to*).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.sim.metrics import lateral_after
from snapnav.sim.procedural import Variation, procedural_scenario
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.simulation import Simulation

pytest.importorskip("mujoco")

ROUTE_M = 6.0
AFTER_M = 2.0  # lateral error counts after this much of the path (the benchmark: 3 m of 8–15)


@pytest.mark.parametrize(
    ("world", "seed"),
    [("corridor", 6), ("hall", 1)],  # the benchmark lost a 0.3 m start in each on the way here
)
def test_offset_and_turned_starts_reach_the_end_on_the_path(world: str, seed: int) -> None:
    sc = procedural_scenario(
        world, seed, Variation.fixed(), half_resolution=True, time_limit_factor=2.0,
        route_m=ROUTE_M,
    )  # fmt: skip
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        ref = taught.path_poses()
        limit = time_limit(sc, taught.duration_s)
        for lateral_m, heading_deg in ((0.3, 0.0), (-0.3, 0.0), (0.0, 10.0)):
            start = repeat_start(sc, lateral_m, math.radians(heading_deg))
            r = repeat(sim, taught.paths["dense"], ref, "dense", start, limit)
            label = f"{sc.name} from {lateral_m:+.1f} m, {heading_deg:+.0f}°"
            assert r.log.states[-1] == "FINISHED", (label, [e.reason for e in r.log.events])
            assert r.metrics.completed, label
            assert r.metrics.final_position_error_m <= 0.1, label
            after = lateral_after(r.log.pose_array(), ref, AFTER_M)
            assert after.max_m <= 0.08, (label, after)
            assert after.rms_m <= 0.03, (label, after)
            v = np.asarray([c[0] for c in r.log.command])
            assert np.all(np.isfinite(v))
            assert np.abs(v).max() <= 0.6, label  # taught at 0.35 m/s: no wild speed


def test_open_world_beyond_the_depth_range_converges_with_triangulated_snapshot_depth() -> None:
    """Open world 17: the matched points lie beyond the 4 m depth range, so at one fallback depth
    a sideways offset looks like a turn. With depths triangulated between taught nodes
    (``NavigatorConfig.taught_depth``, the default) the 0.3 m start converges onto the path;
    with it switched off the same start stays beside it."""
    import dataclasses

    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.core.taught_depth import TaughtDepthConfig

    def without(camera, variant, robot):  # type: ignore[no-untyped-def]
        cfg = NavigatorConfig(variant=variant, robot=robot)
        off = dataclasses.replace(cfg, taught_depth=TaughtDepthConfig(enabled=False))
        return Navigator(camera, off)

    sc = procedural_scenario(
        "open", 17, Variation.fixed(), half_resolution=True, time_limit_factor=2.0, route_m=7.0
    )
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        ref = taught.path_poses()
        limit = time_limit(sc, taught.duration_s)
        start = repeat_start(sc, 0.3, 0.0)
        views = taught.paths["dense"]
        far = np.mean([views.view(i).fallback_fraction for i in range(len(views))])
        assert far > 0.6  # most keypoints have no measured depth
        r = repeat(sim, views, ref, "dense", start, limit)
        assert r.log.states[-1] == "FINISHED"
        assert r.metrics.completed
        after = lateral_after(r.log.pose_array(), ref, 3.0)
        assert after.rms_m <= 0.03, after
        assert after.max_m <= 0.08, after
        r_off = repeat(sim, views, ref, "dense", start, limit, factory=without)
        off = lateral_after(r_off.log.pose_array(), ref, 3.0)
        assert off.rms_m > 2 * after.rms_m, off
        assert off.max_m > 0.1, off
