"""Experiences: recording a repeat run as another appearance of the path, and homing to it."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path as FilePath
from types import SimpleNamespace

import numpy as np
import pytest

from snapnav.core.experiences import ExperienceConfig, Experiences
from snapnav.core.homing.result import FailureReason, HomingResult
from snapnav.core.path import TaughtPath
from snapnav.core.view import View
from snapnav.errors import ConfigError
from snapnav.io.pathmap import PathMap
from test_pathmap import make_view, metadata


def result(inliers: int, magnitude: float = 0.1) -> HomingResult:
    if inliers == 0:
        return HomingResult.failure(FailureReason.TOO_FEW_MATCHES)
    return HomingResult(
        ok=True, twist_camera=np.zeros(6), twist_robot=np.zeros(6), magnitude=magnitude,
        n_matches=inliers + 5, n_inliers=inliers, current_uv=np.zeros((inliers, 2)),
        target_uv=np.zeros((inliers, 2)), fallback_fraction=0.0,
    )  # fmt: skip


def path_of(n: int, rng: np.random.Generator) -> TaughtPath:
    p = TaughtPath(metadata())
    for i in range(n):
        p.append(make_view(rng, 10), float(i))
    return p


def test_recording_keeps_the_frame_closest_to_each_node() -> None:
    rng = np.random.default_rng(0)
    path = path_of(5, rng)
    exp = Experiences(path, "dusk", ExperienceConfig(min_inliers=20))
    frames = [make_view(rng, 8, stamp=float(k)) for k in range(9)]
    # node 1: three frames, the middle one closest; node 2: one weak homing only
    for k, (node, h) in enumerate(
        [
            (1, result(40, 0.3)),
            (1, result(40, 0.05)),
            (1, result(40, 0.2)),
            (2, result(10, 0.01)),
            (3, result(30, 0.2)),
        ]
    ):
        exp.observe(True, node, frames[k], h)
    exp.observe(False, None, None, None)  # a double check: the pending node is written
    exp.observe(True, 4, frames[6], result(50, 0.1))  # after the check: node 4 pending
    exp.flush()
    assert path.experience_names() == ["dusk"]
    assert path.experiences(1)["dusk"].view is frames[1]
    assert path.experiences(2) == {}  # too few inliers: not recorded
    assert path.experiences(3)["dusk"].view is frames[4]
    assert path.experiences(4)["dusk"].view is frames[6]
    assert exp.recorded == 3


def test_homing_takes_the_view_with_most_inliers_and_never_the_one_being_recorded() -> None:
    rng = np.random.default_rng(1)
    path = path_of(3, rng)
    snow, dusk = make_view(rng, 5), make_view(rng, 6)
    path.add_experience("snow", 1, snow)
    path.add_experience("dusk", 1, dusk)
    scores = {id(snow): 80, id(dusk): 30}

    def home(v: View) -> HomingResult:
        return result(scores[id(v)])

    exp = Experiences(path, config=ExperienceConfig(weak_inliers=60))
    assert exp.active
    assert exp.best(home, 1, result(50)).n_inliers == 80  # weak: the best experience
    assert exp.best(home, 1, result(70)).n_inliers == 70  # good: the privileged view is kept
    assert exp.best(home, 0, result(50)).n_inliers == 50  # node 0 has no experiences
    assert exp.best(home, 1, result(0)).n_inliers == 80  # a failed privileged homing
    never = Experiences(path, config=ExperienceConfig(weak_inliers=0))
    assert never.best(home, 1, result(5)).n_inliers == 5  # weak_inliers 0: only on failure
    only_one = Experiences(path, config=ExperienceConfig(max_per_frame=1))
    only_one.best(home, 1, result(1))  # learns which experience matches: snow
    assert only_one.best(home, 1, result(1)).n_inliers == 80
    recording = Experiences(path, "snow")
    assert [id(v) for v in recording.views(1)] == [id(dusk)]


def test_recording_needs_a_writable_path(tmp_path: FilePath) -> None:
    rng = np.random.default_rng(2)
    file = tmp_path / "m.snapmap"
    with PathMap.create(file, metadata()) as m:
        m.append(make_view(rng, 10), 0.0)
    with PathMap.open(file) as m:
        with pytest.raises(ConfigError, match="writable"):
            Experiences(m, "dusk")
        assert not Experiences(m).active
    with PathMap.resume(file) as m:
        exp = Experiences(m, "dusk")
        exp.observe(True, 0, make_view(rng, 7), result(40))
        exp.flush()
    with PathMap.open(file) as m:
        assert m.experience_names() == ["dusk"]
        assert Experiences(m).active
    with pytest.raises(ConfigError):
        ExperienceConfig(min_inliers=0)


@contextmanager
def glare_corridor(exposure_ev: float) -> Iterator[SimpleNamespace]:
    """A procedural corridor (320×240, 5 m) taught densely in its own light, its simulation set
    to repeat ``exposure_ev`` brighter: ``sim``, ``scenario``, ``path``, ``ref`` (the taught
    trajectory) and ``limit`` (the repeat time limit)."""
    from snapnav.sim.appearance import Appearance
    from snapnav.sim.procedural import Variation, procedural_scenario
    from snapnav.sim.runner import teach, time_limit
    from snapnav.sim.simulation import Simulation

    sc = procedural_scenario("corridor", 2, Variation.fixed(), half_resolution=True, route_m=5.0)
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        sim.scenario = sc.with_(repeat_appearance=Appearance("glare", exposure_ev=exposure_ev))
        yield SimpleNamespace(
            sim=sim, scenario=sc, path=taught.paths["dense"], ref=taught.path_poses(),
            limit=time_limit(sc, taught.duration_s),
        )  # fmt: skip


def test_a_recorded_experience_makes_weak_homing_strong_in_closed_loop() -> None:
    """Simulated corridor, taught in its own light, repeated 2 EV brighter (highlights clip:
    with CLAHE, the default, the season and dusk presets leave this corridor's homing strong):
    once as it is, once recording the experience, once homing to it. Ground truth from the
    simulator; a homing is weak below ``ExperienceConfig.weak_inliers`` (60) inliers."""
    from snapnav.sim.metrics import lateral_after
    from snapnav.sim.runner import repeat, repeat_start

    with glare_corridor(2.0) as c:
        path, ref = c.path, c.ref
        runs = {}
        for label, record in (("plain", None), ("record", "glare"), ("with", None)):
            runs[label] = repeat(c.sim, path, ref, "dense", repeat_start(c.scenario), c.limit,
                                 label=label, experience=record)  # fmt: skip
    assert path.experience_names() == ["glare"]
    recorded = sum(bool(path.experiences(i)) for i in range(len(path)))
    assert recorded >= 0.8 * len(path)
    for r in runs.values():
        assert r.log.states[-1] == "FINISHED"
    assert lateral_after(runs["with"].log.pose_array(), ref, 1.0).rms_m <= 0.03

    def weak(label: str) -> float:
        """The share of the run's homings weaker than 60 inliers."""
        counts = np.asarray([k for k in runs[label].log.inliers if k])
        return float(np.mean(counts < 60))

    assert weak("with") <= 0.5 * weak("plain"), (weak("with"), weak("plain"))


def test_a_homing_to_an_experience_is_moved_to_the_node_by_its_offset() -> None:
    from snapnav.core.experiences import shifted

    r = result(40)
    r = HomingResult(**{**r.__dict__, "twist_robot": np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0]),
                        "gain": 2.0})  # fmt: skip
    # the experience's frame lies 0.1 m ahead; the node 0.05 m left of that frame
    s = shifted(r, (0.0, 0.05, 0.0), 0.5)
    assert np.allclose(s.twist_robot, [0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    assert s.magnitude == pytest.approx(np.hypot(0.1, 0.05))
    # turned: the frame faces 90° left, so "ahead of it" is the robot's left
    turned = HomingResult(**{**r.__dict__, "twist_robot": np.array([0.0, 0, 0, 0, 0, np.pi])})
    t = shifted(turned, (0.1, 0.0, 0.1), 0.5)
    assert np.allclose(t.twist_robot[[0, 1, 5]], [0.0, 0.2, np.pi + 0.2])
    assert shifted(result(0), (1.0, 1.0, 1.0), 0.5).ok is False
    assert shifted(r, (0.0, 0.0, 0.0), 0.5) is r


def test_the_sim_command_refuses_a_bad_experience_name_before_running(tmp_path: FilePath) -> None:
    from typer.testing import CliRunner

    from snapnav.cli import _register_all, app

    _register_all()
    out = tmp_path / "report"
    result = CliRunner().invoke(app, ["sim", "office", "--experience", "", "--out", str(out)])
    assert result.exit_code == 1
    assert "experience name" in result.output
    assert not out.exists()  # nothing ran, nothing was written
