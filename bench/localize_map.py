"""Benchmark of localization on a 10,000-node map of rendered worlds, against ground truth.

The map. Procedural worlds of the simulator (``corridor``, ``hall`` and ``open``, seeds 0, 1, …;
``Variation.fixed()``: a 10 Hz camera at 640×480, taught at 0.35 m/s, so dense nodes are 3.5 cm
apart) are taught one after the other with the default dense navigator, and their nodes joined
into one ``PathMap`` file of 10,000 nodes (about 30 worlds, 350 m of routes), with the place
index stored in it as ``Navigator.stop_teach`` does. Every node's true pose and world are kept
beside it. The map file and the rendered frames are cached under ``bench/cache/`` (ignored by
git); the map is rebuilt when the feature configuration changes.

The queries. In every world, poses *between* two consecutive nodes (a random fraction of the
way), moved up to ±0.1 m sideways and turned up to ±3°, rendered under the teach run's light
(``same``) and under every other appearance preset (``snapnav.sim.appearance.PRESETS``: bright,
dark, dusk, gamma, hunting, shadows, season), each query at its own time (0–10 s: the hunting
exposure and the moving shadows depend on it). Each is localized with ``Navigator.localize``
(default configuration: the place index's shortlist, then homing): *correct* when the best node
is in the query's world and within 0.3 m of the query's true position; also reported, within 2
nodes of the two nodes the query lies between. A localization that returns no node is a
failure.

Time to the first command. In a fresh process (imports done before the clock starts, faiss's
included, which snapnav imports on first use: a node imports it when it starts, not when the
robot is put down; the map file is in the page cache, it was just written): open the map file,
construct the navigator, ``start_repeat``, and ``step`` the first frame — describe, load the
stored place index, localize — until the step returns its command (a stop: the navigator is
localizing). The supervisor localizes over start frames until its belief is confident; the same
frame is fed again at 30 Hz (the robot stands still) until it repeats, and the time to that
first command of the repeat is reported too. One more process then drives on through frames
rendered along the taught path of one world (open loop, 10 Hz): the step's latency on the
10,000-node map, and the peak resident memory (``VmHWM``) of that process, which holds only its
own frames.

Experiences (``--experience PRESET``, a separate results file). A copy of the map gets an
experience named after an appearance preset (``snapnav.core.experiences``): every node seen once
more under that preset, from its taught pose moved up to ±3 cm sideways and ±1° (a person
driving the path again), at its own time, described with the map's detector and added with the
node's pose relative to the view (``PathMap.add_experience``). The queries of that light and of
the teach run's light are localized again by a navigator repeating the copy (its experiences
then rank their nodes in the place index's shortlist and are homed to as well), beside the same
queries on the map without the experience. The experience views are rendered at other poses
and times than the queries. The copy stores the experiences' index, as a repeat on a writable
map does (made once: ``experience_index_s``); ``index_ready_s`` is the time the repeating
navigator then takes to have its index with the experiences.

``--auto`` with ``--experience``: the copy keeps only what an automatic experience
(``ExperienceConfig.auto``) records of those views when they come, node after node, as the
frames of one repeat, each homed to its node's taught view: the weak nodes (fewer than
``weak_inliers``, 60, but at least ``min_inliers``, 20, inliers), and every node of a stretch
where a quarter of the last 30 nodes were weak. It reports how many nodes that keeps, and the
queries localized on that copy as the default does (automatic experiences serve homing only:
the same as without) and with ``ExperienceConfig.localize_auto``.

    .venv/bin/python bench/localize_map.py        # writes bench/results/localize_map.json
    .venv/bin/python bench/localize_map.py --experience season   # localize_map_experience.json
    .venv/bin/python bench/localize_map.py --experience season --auto
                                                  # localize_map_experience_auto.json

Combinations (``--combinations``, a separate results file): the queries of the teach run's light
rendered again, same poses and times, under each combination of presets of
``snapnav.sim.appearance.COMBINATIONS`` (a season at dusk, a sunny hour with moving shadows, a
hunting exposure in another season) and localized on the map as above.

    .venv/bin/python bench/localize_map.py --combinations   # localize_map_combinations.json

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from numpy.typing import NDArray

import snapnav
from snapnav.core.experiences import Experiences
from snapnav.core.features import FeatureConfig
from snapnav.core.frame import Frame
from snapnav.core.localize.place_index import PlaceIndex
from snapnav.core.localize.search import build_index, stored_index
from snapnav.core.navigator import PLACE_INDEX_KEY, Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata
from snapnav.sim import runner
from snapnav.sim.appearance import COMBINATIONS, PRESETS, appearance_preset
from snapnav.sim.poses import Pose2D, wrap_angle
from snapnav.sim.procedural.scenario import procedural_scenario
from snapnav.sim.procedural.variation import Variation
from snapnav.sim.simulation import Simulation

sys.path.insert(0, str(FilePath(__file__).resolve().parent))
from provenance import git_commit, load_average, provenance
from sequences import _pack, _unpack

RESULTS = FilePath(__file__).resolve().parent / "results" / "localize_map.json"
CACHE = FilePath(__file__).resolve().parent / "cache" / "localize_map"
KINDS = ("corridor", "hall", "open")
LIGHTS = tuple(PRESETS)  # "same" first
CORRECT_M = 0.3
#: Bumped when what the cached map holds changes (2: the place index stored as packed arrays;
#: 3: the nodes' thumbnails, as a taught map has them; 4: int8 glance codes in the index;
#: 5: the inverted file's entries as uint16 nodes and float32 weights).
CACHE_VERSION = 5


def _worlds() -> Any:
    """(kind, seed) in the order the map joins them."""
    seed = 0
    while True:
        for kind in KINDS:
            yield kind, seed
        seed += 1


def _feature_key(cfg: NavigatorConfig) -> str:
    f: FeatureConfig = cfg.homing.features
    text = json.dumps([f.type, sorted(f.params.items()), f.max_features, f.grid, f.normalize,
                       CACHE_VERSION])  # fmt: skip
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def _between(a: tuple[float, ...], b: tuple[float, ...], u: float) -> Pose2D:
    yaw = a[2] + u * wrap_angle(b[2] - a[2])
    return Pose2D(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), wrap_angle(yaw))


def build(
    n_nodes: int, per_world: int, drive_frames: int, cfg: NavigatorConfig, seed: int,
    fresh: bool = False,
) -> tuple[FilePath, dict[str, Any]]:  # fmt: skip
    """The joined map file, its ground truth, and the rendered query and drive frames (cached;
    ``fresh``: render and build again)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    key = f"{n_nodes}_{_feature_key(cfg)}"
    file, truth_file = CACHE / f"map_{key}.snapmap", CACHE / f"map_{key}.json"
    frames_file = CACHE / f"frames_{n_nodes}_{per_world}_{drive_frames}_{seed}_{len(LIGHTS)}.npz"
    if not fresh and file.exists() and truth_file.exists() and frames_file.exists():
        _current_index(file, cfg)
        return file, json.loads(truth_file.read_text())
    rng = np.random.default_rng(seed)
    tmp = file.with_suffix(".tmp")
    tmp.unlink(missing_ok=True)
    cam = procedural_scenario("corridor", 0, Variation.fixed()).camera
    meta = MapMetadata(camera=cam, variant="dense", robot="diff_drive", name="joined worlds")
    node_world: list[int] = []
    node_pose: list[list[float]] = []
    worlds: list[str] = []
    q_img: list[NDArray[np.uint8]] = []
    q_dep: list[NDArray[np.float32]] = []
    queries: list[dict[str, Any]] = []
    drive: dict[str, Any] = {}
    t0 = time.perf_counter()
    offset = 0.0
    with snapnav.PathMap.create(tmp, meta) as store:
        for kind, wseed in _worlds():
            if len(store) >= n_nodes:
                break
            sc = procedural_scenario(kind, wseed, Variation.fixed())
            with Simulation(sc) as sim:
                taught = runner.teach(sim, ["dense"])
                path = taught.paths["dense"]
                poses = taught.node_poses["dense"]
                w = len(worlds)
                worlds.append(sc.name)
                first = len(store)
                take = min(len(path), n_nodes - first)
                for i in range(take):
                    node = path.node(i)
                    store.append(node.view, offset + node.stamp, node.command_twist,
                                 node.thumbnail)  # fmt: skip
                    node_world.append(w)
                    node_pose.append(list(poses[i]))
                offset += path.stamp(take - 1) + 10.0
                _render_queries(sim, w, poses[:take], first, per_world, rng, q_img, q_dep, queries)
                if not drive and take > drive_frames + 40:
                    drive = _render_drive(sim, w, poses, first, drive_frames, q_img, q_dep)
            print(f"  {sc.name}: {take} nodes, {len(store)} in the map "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        index = build_index(store, cfg.place_index)  # as Navigator.stop_teach builds it
        store.store_derived(PLACE_INDEX_KEY, index.to_bytes())
    tmp.replace(file)
    img, img_off = _pack(q_img)
    dep, dep_off = _pack(q_dep)
    np.savez(frames_file, img=img, img_off=img_off, dep=dep, dep_off=dep_off)
    truth = {"worlds": worlds, "node_world": node_world, "node_pose": node_pose,
             "queries": queries, "drive": drive, "build_s": time.perf_counter() - t0,
             "built_at_commit": git_commit(), "frames_file": frames_file.name,
             "size": [cam.width, cam.height]}  # fmt: skip
    truth_file.write_text(json.dumps(truth))
    return file, truth


def _render_queries(
    sim: Simulation, world: int, poses: list[tuple[float, float, float]], first: int, n: int,
    rng: np.random.Generator, images: list[Any], depths: list[Any], out: list[dict[str, Any]],
) -> None:  # fmt: skip
    """``n`` poses between consecutive nodes, each rendered under every light (one light at a
    time: a change of season rebuilds the world)."""
    picks = []
    for k in rng.choice(np.arange(5, len(poses) - 6), n, replace=False):
        u = float(rng.uniform(0.1, 0.9))
        base = _between(poses[int(k)], poses[int(k) + 1], u)
        pose = base.offset(lateral_m=float(rng.uniform(-0.1, 0.1)),
                           heading_rad=math.radians(float(rng.uniform(-3, 3))))  # fmt: skip
        picks.append((int(k), pose, float(rng.uniform(0.0, 10.0))))
    for light in LIGHTS:
        sim.set_appearance(None if light == "same" else PRESETS[light])
        for k, pose, stamp in picks:
            sim.place(pose)
            frame = sim.capture(stamp)
            out.append({"world": world, "pose": [pose.x, pose.y, pose.yaw], "light": light,
                        "near_node": first + k, "stamp": stamp, "frame": len(images)})  # fmt: skip
            images.append(frame.image)
            depths.append(np.asarray(frame.depth, np.float32))
    sim.set_appearance(None)


def _render_drive(
    sim: Simulation, world: int, poses: list[tuple[float, float, float]], first: int, n: int,
    images: list[Any], depths: list[Any],
) -> dict[str, Any]:  # fmt: skip
    """Frames along the taught path from node 20 on, between consecutive nodes (open loop)."""
    start = len(images)
    for j in range(n):
        pose = _between(poses[20 + j], poses[21 + j], 0.5)
        sim.place(pose)
        frame = sim.capture(0.0)
        images.append(frame.image)
        depths.append(np.asarray(frame.depth, np.float32))
    return {"world": world, "first_frame": start, "frames": n, "start_node": first + 20}


def combination_queries(
    truth: dict[str, Any], lights: tuple[str, ...], fresh: bool = False
) -> dict[str, Any]:
    """``truth`` with the queries of ``lights`` (presets joined by '+') added: the poses and
    times of the teach light's queries rendered under each (cached beside the map)."""
    key = hashlib.sha1(json.dumps([truth["frames_file"], lights]).encode()).hexdigest()[:10]
    frames_file = CACHE / f"combinations_{key}.npz"
    same = [q for q in truth["queries"] if q["light"] == "same"]
    with np.load(CACHE / truth["frames_file"]) as z:
        base = len(z["img_off"]) - 1  # the query and drive frames rendered with the map
    added = [q | {"light": light, "frame": base + i * len(same) + j}
             for i, light in enumerate(lights) for j, q in enumerate(same)]  # fmt: skip
    if fresh or not frames_file.exists():
        images: list[Any] = [None] * len(added)
        depths: list[Any] = [None] * len(added)
        t0 = time.perf_counter()
        for w, (kind, wseed) in zip(range(len(truth["worlds"])), _worlds(), strict=False):
            sc = procedural_scenario(kind, wseed, Variation.fixed())
            assert sc.name == truth["worlds"][w], (sc.name, truth["worlds"][w])
            with Simulation(sc) as sim:
                for light in lights:
                    sim.set_appearance(appearance_preset(light))
                    for m, q in enumerate(added):
                        if q["world"] != w or q["light"] != light:
                            continue
                        sim.place(Pose2D(*q["pose"]))
                        frame = sim.capture(q["stamp"])
                        images[m] = frame.image
                        depths[m] = np.asarray(frame.depth, np.float32)
            print(f"  {sc.name}: {len(lights)} combinations rendered "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        img, img_off = _pack(images)
        dep, dep_off = _pack(depths)
        np.savez(frames_file, img=img, img_off=img_off, dep=dep, dep_off=dep_off)
    return truth | {"queries": truth["queries"] + added, "extra_frames_file": frames_file.name}


def _frames(truth: dict[str, Any]) -> tuple[list[Any], list[Any]]:
    w, h = truth["size"]
    images: list[Any] = []
    depths: list[Any] = []
    for name in (truth["frames_file"], truth.get("extra_frames_file")):
        if name is None:
            continue
        z = np.load(CACHE / name)
        images += list(_unpack(z["img"], z["img_off"], (h, w, 3), np.uint8))
        depths += list(_unpack(z["dep"], z["dep_off"], (h, w), np.float32))
    return images, depths


def evaluate(
    file: FilePath, truth: dict[str, Any], cfg: NavigatorConfig,
    lights: tuple[str, ...] = LIGHTS, repeating: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Localize every query of ``lights``; accuracy against the true pose, per light.
    ``repeating``: as a navigator repeating the map does (its experiences rank and are homed
    to), not as a bare ``localize`` of the map."""
    images, depths = _frames(truth)
    path = snapnav.PathMap.open(file)
    nav = Navigator(path.metadata.camera, cfg)
    if repeating:
        nav.start_repeat(path)
    t_index = time.perf_counter()
    nav.place_index(path)
    index_s = time.perf_counter() - t_index
    node_world = np.asarray(truth["node_world"])
    node_pose = np.asarray(truth["node_pose"])
    rows: list[dict[str, Any]] = []
    for q in truth["queries"]:
        if q["light"] not in lights:
            continue
        k = q["frame"]
        t0 = time.perf_counter()
        res = nav.localize(Frame(images[k], 1.0, depths[k]), path)
        dt = time.perf_counter() - t0
        best = res.best.index if (res.ok and res.best is not None) else None
        row: dict[str, Any] = {"light": q["light"], "seconds": dt, "best": best}
        if best is None:
            row.update(correct=False, within_2_nodes=False, failed=True, error_m=math.inf,
                       same_world=False)  # fmt: skip
        else:
            same = bool(node_world[best] == q["world"])
            err = float(np.hypot(*(node_pose[best, :2] - np.asarray(q["pose"][:2]))))
            err = err if same else math.inf
            near = q["near_node"] - 2 <= best <= q["near_node"] + 3  # nodes k, k+1 ± 2
            row.update(correct=same and err <= CORRECT_M, within_2_nodes=same and near,
                       failed=False, error_m=err, same_world=same)  # fmt: skip
        rows.append(row)
    path.close()
    out: dict[str, Any] = {"queries": len(rows), "correct_within_m": CORRECT_M,
                           "index_ready_s": index_s, "per_light": {}}  # fmt: skip
    for light in ("all", *lights):
        sel = [r for r in rows if light in ("all", r["light"])]
        err = np.asarray([r["error_m"] for r in sel])
        t = np.asarray([r["seconds"] for r in sel]) * 1e3
        out["per_light"][light] = {
            "queries": len(sel),
            "correct": round(float(np.mean([r["correct"] for r in sel])), 4),
            "within_2_nodes": round(float(np.mean([r["within_2_nodes"] for r in sel])), 4),
            "failed_no_node": int(sum(r["failed"] for r in sel)),
            "wrong_world": int(sum(not r["failed"] and not r["same_world"] for r in sel)),
            "within_0.1m": round(float(np.mean(err <= 0.1)), 4),
            "within_1m": round(float(np.mean(err <= 1.0)), 4),
            "error_m_median_of_correct": (
                round(float(np.median(err[err <= CORRECT_M])), 4) if np.any(err <= CORRECT_M)
                else None
            ),
            "localize_ms": {"median": float(np.median(t)), "p95": float(np.percentile(t, 95)),
                            "max": float(t.max())},
        }  # fmt: skip
    return out


def experience_map(
    file: FilePath, truth: dict[str, Any], cfg: NavigatorConfig, preset: str, seed: int,
    fresh: bool = False,
) -> tuple[FilePath, dict[str, Any]]:  # fmt: skip
    """A copy of ``file`` with experience ``preset``: every node seen again under that preset
    from its pose moved ±3 cm sideways and ±1°, at a random time (cached beside the map)."""
    out = file.with_name(f"{file.stem}_experience_{preset}.snapmap")
    info_file = out.with_suffix(".json")
    if not fresh and out.exists() and info_file.exists():
        info = json.loads(info_file.read_text())
        if "experience_index_s" not in info:  # a copy made before maps stored it
            info["experience_index_s"] = _store_experience_index(out, cfg)
            info_file.write_text(json.dumps(info))
        return out, info
    rng = np.random.default_rng(seed + 1)
    tmp = out.with_suffix(".tmp")
    shutil.copyfile(file, tmp)
    t0 = time.perf_counter()
    node_world = np.asarray(truth["node_world"])
    node_pose = truth["node_pose"]
    added = 0
    with snapnav.PathMap.resume(tmp) as store:
        homing = Navigator(store.metadata.camera, cfg).homing
        for w, (kind, wseed) in zip(range(len(truth["worlds"])), _worlds(), strict=False):
            sc = procedural_scenario(kind, wseed, Variation.fixed())
            assert sc.name == truth["worlds"][w], (sc.name, truth["worlds"][w])
            with Simulation(sc) as sim:
                sim.set_appearance(PRESETS[preset])
                for node in np.flatnonzero(node_world == w).tolist():
                    x, y, yaw = node_pose[node]
                    seen = Pose2D(x, y, yaw).offset(
                        lateral_m=float(rng.uniform(-0.03, 0.03)),
                        heading_rad=math.radians(float(rng.uniform(-1.0, 1.0))),
                    )  # fmt: skip
                    sim.place(seen)
                    frame = sim.capture(float(rng.uniform(0.0, 10.0)))
                    view = homing.describe(frame.image, frame.depth)
                    c, s_ = math.cos(seen.yaw), math.sin(seen.yaw)
                    dx, dy = x - seen.x, y - seen.y  # the node's pose in the view's frame
                    offset = (c * dx + s_ * dy, -s_ * dx + c * dy, wrap_angle(yaw - seen.yaw))
                    store.add_experience(preset, node, view, offset)
                    added += 1
            print(f"  {sc.name}: experience {preset!r}, {added} nodes "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    build_s = time.perf_counter() - t0
    index_s = _store_experience_index(tmp, cfg)
    tmp.replace(out)
    info = {"preset": preset, "nodes": added, "build_s": build_s,
            "experience_index_s": index_s, "built_at_commit": git_commit(),
            "file_mb": out.stat().st_size / 2**20}  # fmt: skip
    info_file.write_text(json.dumps(info))
    return out, info


def auto_map(
    full: FilePath, base: FilePath, cfg: NavigatorConfig, preset: str
) -> tuple[FilePath, dict[str, Any]]:
    """A copy of the map ``base`` with what an automatic experience (``ExperienceConfig.auto``)
    records of the views of experience ``preset`` of ``full`` (its copy with the experience at
    every node): the views go, node after node in the map's order, through
    :class:`~snapnav.core.experiences.Experiences` as the frames of one repeat, each with its
    homing to the node's taught view (module docstring). Cached beside the map, made again
    when ``full`` is newer."""
    out = full.with_name(f"{full.stem}_auto.snapmap")
    info_file = out.with_suffix(".json")
    if out.exists() and info_file.exists() and out.stat().st_mtime >= full.stat().st_mtime:
        return out, json.loads(info_file.read_text())
    tmp = out.with_suffix(".tmp")
    shutil.copyfile(base, tmp)
    t0 = time.perf_counter()
    rule = dataclasses.replace(cfg.experiences, auto=True)
    strong = untrusted = 0
    with snapnav.PathMap.open(full) as src, snapnav.PathMap.resume(tmp) as store:
        homing = Navigator(store.metadata.camera, cfg).homing
        exp = Experiences(store, None, rule)
        n_nodes = len(store)
        for node in range(n_nodes):
            e = src.experiences(node).get(preset)
            if e is None:
                continue
            r = homing.home(e.view, store.view(node))
            n_in = r.n_inliers if r.ok else 0
            strong += n_in >= rule.weak_inliers
            untrusted += n_in < rule.min_inliers
            exp.observe(True, node, e.view, r)
        exp.flush()
        name, kept, weak_share = exp.recording, exp.recorded, exp.weak_share
    build_s = time.perf_counter() - t0
    index_s = _store_experience_index(tmp, _localizing_auto(cfg))
    tmp.replace(out)
    info = {"preset": preset, "rule": "ExperienceConfig(auto=True)", "name": name,
            "nodes": kept, "served_by_the_taught_view": strong,
            "fewer_than_min_inliers": untrusted, "weak_share": weak_share,
            "build_s": build_s, "experience_index_s": index_s,
            "built_at_commit": git_commit(), "file_mb": out.stat().st_size / 2**20}  # fmt: skip
    info_file.write_text(json.dumps(info))
    print(f"  automatic experience {name}: {kept} of {n_nodes} nodes recorded, {strong} served "
          f"by the taught view, {untrusted} below min_inliers ({build_s:.0f} s)")  # fmt: skip
    return out, info


def _localizing_auto(cfg: NavigatorConfig) -> NavigatorConfig:
    """``cfg`` with localization using the automatic experiences too (``localize_auto``)."""
    return dataclasses.replace(
        cfg, experiences=dataclasses.replace(cfg.experiences, localize_auto=True)
    )


def _current_index(file: FilePath, cfg: NavigatorConfig) -> None:
    """Store the place index again in a cached map whose stored one was made with other glance
    options (derived data: the index a map taught with ``cfg`` stores), so that opening the
    map does not code its thumbnails afresh."""
    with snapnav.PathMap.open(file) as path:
        data = path.read_derived(PLACE_INDEX_KEY)
    if data is not None and PlaceIndex.from_bytes(data, cfg.place_index).has_glance:
        return  # the stored glance codes are this configuration's
    with snapnav.PathMap.resume(file) as store:
        index = stored_index(store, cfg.place_index) or build_index(store, cfg.place_index)
        store.store_derived(PLACE_INDEX_KEY, index.to_bytes())
    print(f"  {file.name}: place index stored again with the current glance options")


def _store_experience_index(file: FilePath, cfg: NavigatorConfig) -> float:
    """Make and store the experiences' index in ``file`` as a repeat on the writable map does
    (``Navigator.place_index``); the seconds it took."""
    t0 = time.perf_counter()
    with snapnav.PathMap.resume(file) as store:
        nav = Navigator(store.metadata.camera, cfg)
        nav.start_repeat(store)
        assert nav.place_index().has_experiences
    return time.perf_counter() - t0


def _near(start: dict[str, Any], truth: dict[str, Any], nodes: int = 9) -> bool:
    """Whether a start localized in its world within ``nodes`` (9 × 3.5 cm ≈ 0.3 m)."""
    got, want, world = start["localized_node"], start["true_start_node"], truth["node_world"]
    return got is not None and world[got] == world[want] and abs(got - want) <= nodes


def _vm_hwm_mb() -> float:
    for line in FilePath("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def child(file: FilePath, frames_file: FilePath, start_node: int) -> dict[str, Any]:
    """One fresh start (see the module docstring); run in its own process. ``frames_file``
    holds only this start's frames: the first is the robot standing at its start (fed again,
    30 frames a second, while the navigator localizes), the rest a drive on from there."""
    import faiss  # noqa: F401 - an import, done at start-up like the others (module docstring)

    z = np.load(frames_file)
    images, depths = list(z["images"]), list(z["depths"])
    cfg = NavigatorConfig(variant="dense")
    out: dict[str, Any] = {"rss_mb_before_open": _vm_hwm_mb(), "true_start_node": start_node}
    t0 = time.perf_counter()
    path = snapnav.PathMap.open(file)
    t_open = time.perf_counter()
    nav = Navigator(path.metadata.camera, cfg)
    nav.start_repeat(path)
    stamp, k = 100.0, 0
    first = nav.step(Frame(images[0], stamp, depths[0]))
    t1 = time.perf_counter()
    step, localizing = first, 1
    while step.state is snapnav.SupervisorState.LOCALIZING and localizing < 30:
        stamp += 1.0 / 30.0
        step = nav.step(Frame(images[0], stamp, depths[0]))
        localizing += 1
    t2 = time.perf_counter()
    best = next((e.node_index for e in step.events if e.trigger.value == "localized"), None)
    out.update(first_command_s=t1 - t0, open_s=t_open - t0, start_frames=localizing,
               repeating_command_s=t2 - t0, state_after_start=step.state.name,
               localized_node=best if best is not None else step.node_index)  # fmt: skip
    steps: list[float] = []
    for k in range(1, len(images)):
        stamp += 0.1
        t = time.perf_counter()
        nav.step(Frame(images[k], stamp, depths[k]))
        steps.append(time.perf_counter() - t)
    if steps:
        a = np.asarray(steps) * 1e3
        out.update(steps=len(steps), step_median_ms=float(np.median(a)),
                   step_p95_ms=float(np.percentile(a, 95)), step_max_ms=float(a.max()),
                   final_state=nav.state.name)  # fmt: skip
    out["peak_rss_mb"] = _vm_hwm_mb()
    path.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", type=int, default=10000)
    ap.add_argument("--per-world", type=int, default=7, help="query poses per world")
    ap.add_argument("--drive-frames", type=int, default=150)
    ap.add_argument("--starts", type=int, default=5, help="fresh processes timed from a query")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fresh", action="store_true", help="render and build the map again")
    ap.add_argument("--out", type=FilePath, default=RESULTS)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--experience", choices=[p for p in PRESETS if p != "same"],
                    help="instead: the queries of this light with an experience of it "
                         "(module docstring); writes localize_map_experience.json")  # fmt: skip
    ap.add_argument("--combinations", action="store_true",
                    help="instead: the queries under the combinations of presets "
                         "(COMBINATIONS); writes localize_map_combinations.json")  # fmt: skip
    ap.add_argument("--auto", action="store_true",
                    help="with --experience: only the views an automatic experience "
                         "records; writes localize_map_experience_auto.json")  # fmt: skip
    args = ap.parse_args(argv)
    if args.child is not None:
        file, frames_file, node = args.child
        print(json.dumps(child(FilePath(file), FilePath(frames_file), int(node))))
        return 0
    load0 = load_average()
    cfg = NavigatorConfig(variant="dense")
    file, truth = build(args.nodes, args.per_world, args.drive_frames, cfg, args.seed, args.fresh)
    if args.experience is not None:
        return _with_experience(args, file, truth, cfg, load0)
    if args.combinations:
        return _combinations(args, file, truth, cfg, load0)
    out: dict[str, Any] = {
        "benchmark": "localize_map",
        "map": {"file_mb": file.stat().st_size / 2**20, "nodes": len(truth["node_world"]),
                "worlds": truth["worlds"], "size": truth["size"],
                "built_at_commit": truth["built_at_commit"], "build_s": truth["build_s"]},
    }  # fmt: skip
    print(f"map: {out['map']['nodes']} nodes in {len(truth['worlds'])} worlds, "
          f"{out['map']['file_mb']:.0f} MB; {len(truth['queries'])} queries")  # fmt: skip
    out["accuracy"] = evaluate(file, truth, cfg)
    for light, r in out["accuracy"]["per_light"].items():
        ms = r["localize_ms"]
        print(f"  {light:7s}: correct {r['correct']:.1%} of {r['queries']} (failed "
              f"{r['failed_no_node']}, wrong world {r['wrong_world']}), median "
              f"{ms['median']:.0f} ms, p95 {ms['p95']:.0f} ms")  # fmt: skip

    images, depths = _frames(truth)

    def fresh(frames: list[int], node: int) -> dict[str, Any]:
        """A fresh process that starts from ``frames`` (indices into the rendered frames)."""
        part = CACHE / "child_frames.npz"
        np.savez(part, images=np.stack([images[k] for k in frames]),
                 depths=np.stack([depths[k] for k in frames]))  # fmt: skip
        proc = subprocess.run(
            [sys.executable, __file__, "--child", str(file), str(part), str(node)],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        return dict(json.loads(proc.stdout.strip().splitlines()[-1]))

    same = [q for q in truth["queries"] if q["light"] == "same"]
    picks = [same[int(j)] for j in np.linspace(0, len(same) - 1, args.starts).round()]
    starts = [fresh([q["frame"]], q["near_node"]) for q in picks]
    first = [s["first_command_s"] for s in starts]
    moving = [s["repeating_command_s"] for s in starts]
    out["first_command"] = {
        "starts": starts,
        "seconds_median": float(np.median(first)),
        "seconds_max": float(max(first)),
        "repeating_seconds_median": float(np.median(moving)),
        "repeating_seconds_max": float(max(moving)),
        "localized_within_9_nodes": float(np.mean([_near(s, truth) for s in starts])),
    }
    d = truth["drive"]
    out["drive"] = fresh(list(range(d["first_frame"], d["first_frame"] + d["frames"])),
                         d["start_node"])  # fmt: skip
    out["provenance"] = provenance(load0)
    fc = out["first_command"]
    print(f"first command: median {fc['seconds_median']:.3f} s, max {fc['seconds_max']:.3f} s; "
          f"first command of the repeat: median {fc['repeating_seconds_median']:.3f} s; "
          f"drive: {json.dumps(out['drive'])}")  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


def _write(args: argparse.Namespace, out: dict[str, Any], load0: Any) -> int:
    """Write ``out`` (with its provenance) to ``--out``, or beside the default results file
    under the name of its ``benchmark``."""
    out["provenance"] = provenance(load0)
    target = args.out if args.out != RESULTS else RESULTS.with_name(f"{out['benchmark']}.json")
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {target}")
    return 0


def _combinations(
    args: argparse.Namespace, file: FilePath, truth: dict[str, Any], cfg: NavigatorConfig,
    load0: Any,
) -> int:  # fmt: skip
    """``--combinations``: the queries under each combination of presets, on the map."""
    lights = tuple(COMBINATIONS)
    truth = combination_queries(truth, lights, args.fresh)
    out: dict[str, Any] = {"benchmark": "localize_map_combinations",
                           "map": {"nodes": len(truth["node_world"]),
                                   "worlds": len(truth["worlds"])},
                           "accuracy": evaluate(file, truth, cfg, lights)}  # fmt: skip
    for light, r in out["accuracy"]["per_light"].items():
        ms = r["localize_ms"]["median"]
        print(f"  {light:15s}: correct {r['correct']:.1%}, within 2 nodes "
              f"{r['within_2_nodes']:.1%} of {r['queries']} (failed {r['failed_no_node']}, "
              f"wrong world {r['wrong_world']}), median {ms:.0f} ms")  # fmt: skip
    return _write(args, out, load0)


def _with_experience(
    args: argparse.Namespace, file: FilePath, truth: dict[str, Any], cfg: NavigatorConfig,
    load0: Any,
) -> int:  # fmt: skip
    """``--experience``: the queries of that light and of the teach run's light, on the map and
    on its copy with the experience."""
    preset = args.experience
    lights = ("same", preset)
    exp_file, info = experience_map(file, truth, cfg, preset, args.seed, args.fresh)
    bench_name = "localize_map_experience"
    if args.auto:
        exp_file, info = auto_map(exp_file, file, cfg, preset)
        bench_name = "localize_map_experience_auto"
    out: dict[str, Any] = {"benchmark": bench_name, "experience": info,
                           "map": {"nodes": len(truth["node_world"]),
                                   "worlds": len(truth["worlds"])}}  # fmt: skip
    runs = [("without", file, False, cfg), ("with", exp_file, True, cfg)]
    if args.auto:  # the default leaves automatic experiences out of localization: measure both
        runs.append(("with_localize_auto", exp_file, True, _localizing_auto(cfg)))
    for name, f, repeating, run_cfg in runs:
        r = evaluate(f, truth, run_cfg, lights, repeating=repeating)
        out[f"{name}_experience"] = r
        for light in lights:
            x = r["per_light"][light]
            print(f"  {name} the experience, {light:7s}: correct {x['correct']:.1%} of "
                  f"{x['queries']} (failed {x['failed_no_node']}, wrong world "
                  f"{x['wrong_world']}), median {x['localize_ms']['median']:.0f} ms, p95 "
                  f"{x['localize_ms']['p95']:.0f} ms")  # fmt: skip
    return _write(args, out, load0)


if __name__ == "__main__":
    raise SystemExit(main())
