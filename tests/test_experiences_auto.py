"""Experiences recorded by themselves: a repeat writes the nodes its map serves only weakly."""

from __future__ import annotations

from pathlib import Path as FilePath

import numpy as np
import pytest

from snapnav.core.experiences import ExperienceConfig, Experiences, auto_name
from snapnav.errors import ConfigError
from snapnav.io.pathmap import PathMap
from test_experiences import glare_corridor, path_of, result
from test_pathmap import make_view, metadata


def test_weak_only_recording_skips_the_nodes_the_map_still_serves() -> None:
    rng = np.random.default_rng(0)
    path = path_of(4, rng)
    exp = Experiences(path, "dusk", ExperienceConfig(record_nodes="weak"))
    frames = [make_view(rng, 8, stamp=float(k)) for k in range(6)]
    # node 0: weak frames only (30, 45 inliers); node 1: one strong frame among weak ones;
    # node 2: weak but usable; node 3: too weak to trust (10 < min_inliers)
    for k, (node, h) in enumerate(
        [(0, result(30, 0.3)), (0, result(45, 0.1)), (1, result(40, 0.05)),
         (1, result(80, 0.2)), (2, result(25, 0.1)), (3, result(10, 0.01))]
    ):  # fmt: skip
        exp.observe(True, node, frames[k], h)
    exp.flush()
    assert path.experiences(0)["dusk"].view is frames[1]  # the closest weak frame
    assert path.experiences(1) == {}  # a frame homed with 80 ≥ weak_inliers: served
    assert path.experiences(2)["dusk"].view is frames[4]
    assert path.experiences(3) == {}
    assert exp.recorded == 2
    # the default records every node it can, the strong one included
    every = path_of(2, rng)
    all_exp = Experiences(every, "dusk")
    all_exp.observe(True, 1, frames[3], result(80, 0.2))
    all_exp.flush()
    assert "dusk" in every.experiences(1)


def test_auto_names_a_new_experience_on_a_writable_path_only(tmp_path: FilePath) -> None:
    assert auto_name([]) == "auto-1"
    assert auto_name(["auto-1", "dusk", "auto-3"]) == "auto-2"
    rng = np.random.default_rng(1)
    file = tmp_path / "m.snapmap"
    with PathMap.create(file, metadata()) as m:
        m.append(make_view(rng, 10), 0.0)
        m.append(make_view(rng, 10), 1.0)
    cfg = ExperienceConfig(auto=True)
    with PathMap.open(file) as m:  # read-only: an automatic experience is never recorded
        ro = Experiences(m, None, cfg)
        assert ro.recording is None
        ro.observe(True, 0, make_view(rng, 7), result(30))
        ro.flush()
        assert m.experience_names() == []
    for expected in ("auto-1", "auto-2"):
        with PathMap.resume(file) as m:
            exp = Experiences(m, None, cfg)
            assert exp.recording == expected
            exp.observe(True, 0, make_view(rng, 7), result(30))  # weak: recorded
            exp.observe(True, 1, make_view(rng, 7), result(90))  # strong: not
            exp.flush()
    with PathMap.open(file) as m:
        assert m.experience_names() == ["auto-1", "auto-2"]
        assert set(m.experiences(0)) == {"auto-1", "auto-2"}
        assert m.experiences(1) == {}
    # a name given explicitly wins over auto, and records every node (record_nodes "all")
    with PathMap.resume(file) as m:
        named = Experiences(m, "dusk", cfg)
        assert named.recording == "dusk"
        named.observe(True, 1, make_view(rng, 7), result(90))
        named.flush()
        assert "dusk" in m.experiences(1)
    assert Experiences(None, None, cfg).recording is None
    with pytest.raises(ConfigError, match="record_nodes"):
        ExperienceConfig(record_nodes="some")  # type: ignore[arg-type]


def test_a_stretch_of_another_appearance_is_recorded_whole() -> None:
    """Automatic recording: weak nodes only while the map serves the stretch; every node (the
    served ones of the window included) where a quarter of the last 30 nodes were weak."""
    from snapnav.core.experiences import WHOLE_RUN_WINDOW

    rng = np.random.default_rng(3)
    n = 3 * WHOLE_RUN_WINDOW
    path = path_of(n, rng)
    exp = Experiences(path, None, ExperienceConfig(auto=True))
    assert exp.recording == "auto-1"
    view = make_view(rng, 8)
    # nodes 0..29: served but every 10th weak (10 %); 30..59: every other node weak (50 %);
    # 60..89: served again
    weak_nodes = {i for i in range(30) if i % 10 == 0} | {i for i in range(30, 60) if i % 2}
    for i in range(n):
        exp.observe(True, i, view, result(30 if i in weak_nodes else 90))
    exp.flush()
    got = {i for i in range(n) if path.experiences(i)}
    assert weak_nodes <= got  # every weak node
    assert not got & set(range(1, 10))  # served, and never in a window of the changed stretch
    # the changed stretch from where a quarter of the window is weak, served nodes included
    assert set(range(40, 60)) <= got
    assert not got & set(range(80, 90))  # served again: weak nodes only
    assert exp.weak_share == pytest.approx(len(weak_nodes) / n)
    with pytest.raises(ConfigError, match="whole_run_share"):
        ExperienceConfig(whole_run_share=0.0)


def test_automatic_experiences_make_a_changed_light_strong_over_repeats() -> None:
    """Simulated corridor taught in its own light and repeated 3 EV brighter (every homing of a
    repeat without experiences is weaker than ``weak_inliers`` = 60), then with
    ``experiences.auto``: the first run records its weak nodes as ``auto-1``, the second homes
    to them and records only what is still weak, and a repeat in the taught light records
    (almost) nothing. Each run finishes on the path (ground truth from the simulator)."""
    from snapnav.sim.metrics import lateral_after
    from snapnav.sim.runner import auto_experience_navigator as auto
    from snapnav.sim.runner import repeat, repeat_start

    with glare_corridor(3.0) as c:
        sim, sc, path, ref, limit = c.sim, c.scenario, c.path, c.ref, c.limit
        plain = repeat(sim, path, ref, "dense", repeat_start(sc), limit, label="plain")
        assert path.experience_names() == []
        runs = [
            repeat(sim, path, ref, "dense", repeat_start(sc), limit, auto, label=f"auto {k}")
            for k in (1, 2)
        ]
        names_after_glare = path.experience_names()
        sim.scenario = sc  # the taught light again
        same = repeat(sim, path, ref, "dense", repeat_start(sc), limit, auto, label="same")

    def nodes_of(name: str) -> int:
        return sum(name in path.experiences(i) for i in range(len(path)))

    def weak(log_inliers: list[int]) -> float:
        counts = np.asarray([k for k in log_inliers if k])
        return float(np.mean(counts < 60))

    assert names_after_glare[0] == "auto-1"
    first = nodes_of("auto-1")
    second = nodes_of("auto-2") if "auto-2" in names_after_glare else 0
    third = sum(nodes_of(n) for n in path.experience_names() if n not in names_after_glare)
    assert weak(plain.log.inliers) >= 0.9  # the taught views alone are weak everywhere
    assert first >= 0.5 * len(path)
    assert second <= 0.3 * first, (first, second)  # the start's stretch again, not the run
    assert third <= 0.1 * len(path), third
    for r in (plain, *runs, same):
        assert r.log.states[-1] == "FINISHED"
        assert lateral_after(r.log.pose_array(), ref, 1.0).rms_m <= 0.08
    assert weak(runs[1].log.inliers) <= 0.3 * weak(plain.log.inliers), (
        weak(runs[1].log.inliers), weak(plain.log.inliers))  # fmt: skip


def test_localization_uses_named_experiences_and_homing_every_one() -> None:
    """An automatic experience covers only the nodes a repeat could follow, so localization
    (the shortlist's experience views, the verification of candidates) leaves it out; homing
    to a weak node uses it."""
    rng = np.random.default_rng(4)
    path = path_of(3, rng)
    auto_view, dusk_view = make_view(rng, 9), make_view(rng, 9)
    path.add_experience("auto-1", 1, auto_view, (0.0, 0.0, 0.0))
    only_auto = Experiences(path)
    assert only_auto.active
    assert not only_auto.localizing
    assert only_auto.views(1) == []
    assert only_auto.key is None
    assert only_auto.all_views(3) == ([], [])
    homed = []

    def home(v: object) -> object:
        homed.append(v)
        return result(80)

    best = only_auto.best(home, 1, result(10))  # type: ignore[arg-type]
    assert homed == [auto_view]
    assert best.n_inliers == 80
    path.add_experience("dusk", 1, dusk_view, (0.0, 0.0, 0.0))
    both = Experiences(path)
    assert both.localizing
    assert both.views(1) == [dusk_view]
    assert both.all_views(3) == ([1], [dusk_view])
    assert both.key == (("dusk",), None)
    with_auto = Experiences(path, None, ExperienceConfig(localize_auto=True))
    assert with_auto.views(1) == [auto_view, dusk_view]
    assert with_auto.key == (("auto-1", "dusk"), None)
