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
    """Open world 17: most matched points lie beyond the 4 m depth range, so at one fallback
    depth a sideways offset looks like a turn. With depths triangulated between taught nodes
    (``NavigatorConfig.taught_depth``, the default) the 0.3 m start converges onto the path. With
    OpenCV's BRISK detector without normalisation, whose keypoints there are 76 % beyond the
    range, switching the triangulation off leaves the same start beside the path (the default
    ``fast_brisk`` with CLAHE finds enough near corners to converge either way).

    The BRISK runs start at the first node without localizing: from this start BRISK's start
    localization picks node 25-27 instead of 2-4, and whether the double check then catches it
    depends on the noise (1.2 to 9.7 cm after 3 m over five noise seeds), which is not what
    this test is about. The default detector localizes."""

    from snapnav.core.features import FeatureConfig
    from snapnav.core.homing import HomingConfig
    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.core.taught_depth import TaughtDepthConfig

    class AtFirstNode(Navigator):
        def start_repeat(self, path, localize=True, **kw):  # type: ignore[no-untyped-def]
            return super().start_repeat(path, localize=False, **kw)

    def brisk(enabled: bool, at_start: bool = False):  # type: ignore[no-untyped-def]
        def factory(camera, variant, robot):  # type: ignore[no-untyped-def]
            cfg = NavigatorConfig(
                variant=variant,
                robot=robot,
                homing=HomingConfig(features=FeatureConfig(type="brisk", normalize="none")),
                taught_depth=TaughtDepthConfig(enabled=enabled),
            )
            return (AtFirstNode if at_start else Navigator)(camera, cfg)

        return factory

    sc = procedural_scenario(
        "open", 17, Variation.fixed(), half_resolution=True, time_limit_factor=2.0, route_m=7.0
    )
    with Simulation(sc) as sim:
        ref_and_views = {}
        for label, factory in (("default", None), ("brisk", brisk(True))):
            kw = {} if factory is None else {"factory": factory}
            taught = teach(sim, ["dense"], **kw)
            ref_and_views[label] = (taught.path_poses(), taught.paths["dense"], taught.duration_s)
        start = repeat_start(sc, 0.3, 0.0)
        results = {}
        runs = (("default", None), ("brisk", brisk(True, True)), ("off", brisk(False, True)))
        for label, factory in runs:
            ref, views, duration = ref_and_views["default" if label == "default" else "brisk"]
            if label != "default":
                far = np.mean([views.view(i).fallback_fraction for i in range(len(views))])
                assert far > 0.6  # most BRISK keypoints have no measured depth
            kw = {} if factory is None else {"factory": factory}
            r = repeat(sim, views, ref, "dense", start, time_limit(sc, duration), **kw)
            if label != "off":
                assert r.log.states[-1] == "FINISHED", label
                assert r.metrics.completed, label
            results[label] = lateral_after(r.log.pose_array(), ref, 3.0)
        for label in ("default", "brisk"):
            assert results[label].rms_m <= 0.03, (label, results[label])
            assert results[label].max_m <= 0.08, (label, results[label])
        off = results["off"]
        assert off.rms_m > 2 * results["brisk"].rms_m, off
        assert off.max_m > 0.1, off
