"""Benchmark of visual homing: describe + home per 640×480 frame, against the plain OpenCV loop.

What is timed, per configuration (snapnav's default ``fast_brisk``: FAST corners on a 3-level
pyramid, BRISK descriptors; OpenCV's BRISK detector with the same cap, the default before it;
ORB; ``fast_orb``: the same corners, upright ORB descriptors), is one ``describe`` of the
current frame (image and depth) and one ``home`` against the snapshot's View, computed once as
in repeat mode. Beside it, on the same frames in the same run and alternating with it, the
**floor**: the loop any homing with those descriptors must run at the least,
``detectAndCompute`` of the current frame and ``BFMatcher(NORM_HAMMING).knnMatch(k=2)`` against
the snapshot's precomputed descriptors, with OpenCV's BRISK (for ``fast_brisk`` and ``brisk``)
or ORB (with the configuration's ``nfeatures``) and, where different, with OpenCV's defaults.
The ratio floor / snapnav (medians) is the figure: > 1
means snapnav's whole homing is faster than the floor's detection and matching alone.

The frames (``bench/sequences.py`` renders and caches the simulated ones):

- ``rendered_pairs``: the simulator's ``office`` (30 Hz) and procedural ``hall`` worlds; a frame
  rendered 0–0.3 m behind, ±0.15 m beside and ±5° turned from a taught node's pose, against that
  node's frame (both with the Kinect's depth). Accuracy against the simulator's true relative
  pose: the angle between the homing twist (vx, vy, ℓ·ωz) and the node's pose in the robot
  frame (Δx, Δy, ℓ·Δψ), ℓ = 0.5 m; and the share of the matches RANSAC kept.
- ``rendered_repeat``: frames of a closed-loop dense repeat started 0.15 m and 5° beside the
  path, against the node the navigator homed to at that frame; the same accuracy.
- ``photo_stereo``: real stereo photographs with ground-truth disparity — OpenCV's sample
  ``aloeL``/``aloeR`` (``aloeGT``; found offline through ``cv2.samples`` with the opencv-doc data
  directory added) and scikit-image's ``stereo_motorcycle`` — in both directions, cropped to 4:3
  and resized: accuracy is the share of inliers within 3 px of the true disparity.
- ``photo_viewpoint``: OpenCV's ``graf1`` → ``graf3`` (a 40° change of viewpoint) with its
  ground-truth homography: the share of inliers within 3 px of it.
- ``photo_warped``: scikit-image photographs against copies warped by a known homography
  (±4°, ±5 % scale, up to 25 px shift, perspective) with a change of gain (0.7–1.3), offset,
  blur and noise: the share of inliers within 3 px of the homography.
- ``near_copies`` (**synthetic best case**, not a realistic figure): the photographs warped
  without photometric change, ~99 % inliers, RANSAC stops at once.

A pre-filter study (USAC homography / fundamental matrix before RANSAC) and a RANSAC threshold
study follow (``--no-study`` skips them).

    .venv/bin/python bench/homing.py --floor            # writes bench/results/homing.json
    .venv/bin/python bench/homing.py --floor --no-study --repeats 1      # quicker
    .venv/bin/python bench/homing.py --profile          # also the cProfile of the BRISK loop

This is a benchmark, never a test: it asserts nothing and only reports what it measured.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import pstats
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from skimage import color, data

from snapnav import CameraModel
from snapnav.core.camera import forward_looking_pose
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig, HomingResult, VisualHoming, ibvs_twist
from snapnav.core.view import View

sys.path.insert(0, str(Path(__file__).resolve().parent))
import sequences
from provenance import load_average, provenance

PHOTOS = ("astronaut", "camera", "coffee", "chelsea", "rocket")
WARPED = ("astronaut", "camera", "coffee", "chelsea", "rocket", "brick", "gravel",
          "immunohistochemistry", "cat", "coins")  # fmt: skip
OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")
W, H = 640, 480
ELL = 0.5  # the magnitude's length ℓ (m): ω·ℓ is comparable with a speed
RESULTS = Path(__file__).resolve().parent / "results" / "homing.json"

FloatArray = NDArray[np.float64]


def _camera() -> CameraModel:
    return CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=H,
                       T_robot_camera=forward_looking_pose((0.2, 0.0, 0.3)))  # fmt: skip


def _grey(img: NDArray[Any]) -> NDArray[np.uint8]:
    if img.ndim == 3:
        img = (color.rgb2gray(img[..., :3]) * 255).astype(np.uint8)
    return np.asarray(img, np.uint8)


def _photo(name: str) -> NDArray[np.uint8]:
    img = _grey(getattr(data, name)())
    return np.asarray(cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA), np.uint8)


def _homography(rng: np.random.Generator) -> FloatArray:
    """A small random homography about the image centre: rotation, scale, shift, perspective."""
    a = math.radians(rng.uniform(-4, 4))
    s = rng.uniform(0.95, 1.05)
    tx, ty = rng.uniform(-25, 25), rng.uniform(-15, 15)
    C = np.array([[1, 0, W / 2], [0, 1, H / 2], [0, 0, 1.0]])
    A = np.array([[s * math.cos(a), -s * math.sin(a), tx], [s * math.sin(a), s * math.cos(a), ty],
                  [rng.uniform(-4e-5, 4e-5), rng.uniform(-4e-5, 4e-5), 1.0]])  # fmt: skip
    return np.asarray(C @ A @ np.linalg.inv(C), dtype=np.float64)


def _pairs(frames: int, seed: int) -> list[tuple[NDArray[np.uint8], NDArray[np.uint8], FloatArray]]:
    """(snapshot, current, H) with current = snapshot warped by H (H maps snapshot → current)."""
    rng = np.random.default_rng(seed)
    out = []
    for name in PHOTOS:
        snap = _photo(name)
        for _ in range(frames):
            Hm = _homography(rng)
            cur = cv2.warpPerspective(snap, Hm, (W, H), borderMode=cv2.BORDER_REFLECT)
            out.append((snap, np.asarray(cur, np.uint8), Hm))
    return out


# -- the frame sets ----------------------------------------------------------------------------


@dataclass(eq=False)
class Case:
    """One current frame against one snapshot, with what is true about them.

    ``truth`` is one of: ("pose", (Δx, Δy, Δψ)) the snapshot's pose in the current robot frame;
    ("disparity", D, left_is_current) the left image's disparity (px, NaN unknown);
    ("homography", H) mapping snapshot pixels to current pixels."""

    set: str
    camera: CameraModel
    current: NDArray[np.uint8]
    current_depth: NDArray[np.float32] | None
    target_key: str
    target: NDArray[np.uint8]
    target_depth: NDArray[np.float32] | None
    truth: tuple[Any, ...]
    extra: dict[str, Any] = field(default_factory=dict)


def rendered_cases(fresh: bool, n_repeat: int) -> tuple[list[Case], dict[str, Any]]:
    """Pairs and repeat frames of the rendered sequences (``bench/sequences.py``)."""
    cases: list[Case] = []
    info: dict[str, Any] = {}
    for name in sequences.scenarios():
        seq = sequences.get(name, fresh)
        info[name] = sequences.describe_sequence(seq)
        cam, teach = seq.camera, seq.teach
        for p in seq.pairs:
            key = f"{name}/{p.node}"
            cases.append(
                Case(f"rendered_pairs/{name}", cam, p.image, p.depth, key, teach.images[p.node],
                     teach.depths[p.node], ("pose", p.truth))
            )  # fmt: skip
        homed = [k for k, n in enumerate(seq.repeat.nodes) if n >= 0]
        for k in np.asarray(homed)[np.linspace(0, len(homed) - 1, n_repeat).round().astype(int)]:
            node = seq.repeat.nodes[int(k)]
            truth = sequences.relative_pose(seq.repeat.poses[int(k)], teach.poses[node])
            cases.append(Case(f"rendered_repeat/{name}", cam, seq.repeat.images[int(k)],
                              seq.repeat.depths[int(k)], f"{name}/{node}", teach.images[node],
                              teach.depths[node], ("pose", tuple(truth))))  # fmt: skip
    return cases, info


def _crop43(img: NDArray[Any]) -> tuple[NDArray[Any], int, int]:
    """The centred 4:3 crop of an image and its (x0, y0)."""
    h, w = img.shape[:2]
    if w * 3 > h * 4:
        cw = h * 4 // 3
        x0 = (w - cw) // 2
        return img[:, x0 : x0 + cw], x0, 0
    ch = w * 3 // 4
    y0 = (h - ch) // 2
    return img[y0 : y0 + ch], 0, y0


def _stereo(left: NDArray[Any], right: NDArray[Any], disp: NDArray[Any]) -> tuple[Any, ...]:
    """Grey 640×480 left and right views and the left disparity scaled to them."""
    lc, _, _ = _crop43(_grey(left))
    rc, _, _ = _crop43(_grey(right))
    dc, _, _ = _crop43(np.asarray(disp, np.float64))
    scale = W / lc.shape[1]
    size = (W, H)
    L = cv2.resize(lc, size, interpolation=cv2.INTER_AREA)
    R = cv2.resize(rc, size, interpolation=cv2.INTER_AREA)
    D = cv2.resize(dc, size, interpolation=cv2.INTER_NEAREST) * scale
    return np.ascontiguousarray(L), np.ascontiguousarray(R), D


def photo_cases(seed: int, n_warped: int) -> tuple[list[Case], dict[str, Any]]:
    """Real photographs: stereo pairs with true disparity, graf 1→3, warped photographs."""
    cam = _camera()
    cases: list[Case] = []
    found: dict[str, Any] = {"opencv_samples_dir": None, "stereo": [], "viewpoint": []}
    stereo = []
    left, right, disp = data.stereo_motorcycle()
    stereo.append(("motorcycle", *_stereo(left, right, np.where(np.isfinite(disp), disp, np.nan))))
    if OPENCV_DATA.is_dir():
        cv2.samples.addSamplesDataSearchPath(str(OPENCV_DATA))
        found["opencv_samples_dir"] = str(OPENCV_DATA)
    aloe = [cv2.samples.findFile(f, False, True) for f in ("aloeL.jpg", "aloeR.jpg", "aloeGT.png")]
    if all(aloe):
        al, ar, ag = (cv2.imread(f, cv2.IMREAD_UNCHANGED) for f in aloe)
        gt = np.where(ag > 0, ag.astype(np.float64), np.nan)
        stereo.append(("aloe", *_stereo(al[..., ::-1], ar[..., ::-1], gt)))
    for name, L, R, D in stereo:
        found["stereo"].append(name)
        cases.append(
            Case("photo_stereo", cam, L, None, f"{name}/R", R, None, ("disparity", D, True))
        )
        cases.append(
            Case("photo_stereo", cam, R, None, f"{name}/L", L, None, ("disparity", D, False))
        )
    graf = [cv2.samples.findFile(f, False, True) for f in ("graf1.png", "graf3.png", "H1to3p.xml")]
    if all(graf):
        g1, g3 = (cv2.imread(f, cv2.IMREAD_GRAYSCALE) for f in graf[:2])
        fs = cv2.FileStorage(graf[2], cv2.FILE_STORAGE_READ)
        H13 = fs.getFirstTopLevelNode().mat()
        fs.release()
        sx, sy = W / g1.shape[1], H / g1.shape[0]  # 800×640 → 640×480
        S = np.diag([sx, sy, 1.0])
        H13s = S @ H13 @ np.linalg.inv(S)  # graf1 pixels → graf3 pixels, resized
        r1 = np.ascontiguousarray(cv2.resize(g1, (W, H), interpolation=cv2.INTER_AREA))
        r3 = np.ascontiguousarray(cv2.resize(g3, (W, H), interpolation=cv2.INTER_AREA))
        # current graf3, snapshot graf1: H maps snapshot → current
        cases.append(
            Case("photo_viewpoint", cam, r3, None, "graf1", r1, None, ("homography", H13s))
        )
        cases.append(Case("photo_viewpoint", cam, r1, None, "graf3", r3, None,
                          ("homography", np.linalg.inv(H13s))))  # fmt: skip
        found["viewpoint"].append("graf1↔graf3")
    rng = np.random.default_rng(seed)
    for name in WARPED:
        snap = _photo(name)
        for _ in range(n_warped):
            Hm = _homography(rng)
            cur = cv2.warpPerspective(snap, Hm, (W, H), borderMode=cv2.BORDER_REFLECT)
            cur = cv2.GaussianBlur(cur, (0, 0), rng.uniform(0.3, 1.0))
            gain, offset = rng.uniform(0.7, 1.3), rng.uniform(-20, 20)
            noisy = cur.astype(np.float64) * gain + offset + rng.normal(0, 3.0, cur.shape)
            cur = np.clip(noisy, 0, 255).astype(np.uint8)
            cases.append(Case("photo_warped", cam, cur, None, f"warped/{name}", snap, None,
                              ("homography", Hm)))  # fmt: skip
    return cases, found


def near_copy_cases(frames: int, seed: int) -> list[Case]:
    cam = _camera()
    return [Case("near_copies", cam, cur, None, f"copy/{id(snap)}", snap, None, ("homography", Hm))
            for snap, cur, Hm in _pairs(frames, seed)]  # fmt: skip


# -- accuracy ----------------------------------------------------------------------------------


def accuracy(case: Case, r: HomingResult) -> dict[str, float]:
    """What is right about one homing (see the module docstring); empty when it failed."""
    out: dict[str, float] = {}
    if not r.ok:
        return out
    out["inlier_share"] = r.n_inliers / max(r.n_matches, 1)
    kind = case.truth[0]
    if kind == "pose":
        t = np.asarray(case.truth[1], dtype=np.float64)
        want = np.array([t[0], t[1], ELL * t[2]])
        got = np.array([r.twist_robot[0], r.twist_robot[1], ELL * r.twist_robot[5]])
        c = float(want @ got / max(np.linalg.norm(want) * np.linalg.norm(got), 1e-12))
        out["twist_error_deg"] = math.degrees(math.acos(max(-1.0, min(1.0, c))))
        out["heading_sign_right"] = float(np.sign(got[2]) == np.sign(want[2]))
    elif kind == "disparity":
        D, left_current = case.truth[1], case.truth[2]
        pl, pr = (r.current_uv, r.target_uv) if left_current else (r.target_uv, r.current_uv)
        u = np.clip(np.rint(pl[:, 0]).astype(int), 0, W - 1)
        v = np.clip(np.rint(pl[:, 1]).astype(int), 0, H - 1)
        d = D[v, u]
        known = np.isfinite(d)
        err = np.hypot(pl[:, 0] - pr[:, 0] - d, pl[:, 1] - pr[:, 1])
        if known.any():
            out["inliers_true"] = float(np.mean(err[known] <= 3.0))
    else:
        mapped = cv2.perspectiveTransform(r.target_uv.reshape(-1, 1, 2), case.truth[1]).reshape(
            -1, 2
        )
        out["inliers_true"] = float(np.mean(np.linalg.norm(mapped - r.current_uv, axis=1) <= 3.0))
    return out


def _summary_accuracy(rows: list[dict[str, float]], n: int) -> dict[str, Any]:
    ok = [a for a in rows if a]
    out: dict[str, Any] = {"cases": n, "success_rate": round(len(ok) / max(n, 1), 4)}
    for key in ("inlier_share", "inliers_true", "twist_error_deg", "heading_sign_right"):
        vals = np.asarray([a[key] for a in ok if key in a], dtype=np.float64)
        if vals.size:
            out[key] = {"median": round(float(np.median(vals)), 4),
                        "p10": round(float(np.percentile(vals, 10)), 4),
                        "p90": round(float(np.percentile(vals, 90)), 4),
                        "mean": round(float(vals.mean()), 4)}  # fmt: skip
    if ok and "twist_error_deg" in ok[0]:
        errs = np.asarray([a.get("twist_error_deg", 180.0) for a in rows if a] +
                          [180.0] * (n - len(ok)))  # fmt: skip
        out["twist_error_below_30deg"] = round(float(np.mean(errs < 30.0)), 4)
    return out


# -- timing --------------------------------------------------------------------------------------


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    med = float(np.median(a))
    return {"median_ms": round(med, 2), "p95_ms": round(float(np.percentile(a, 95)), 2),
            "mean_ms": round(float(a.mean()), 2), "hz": round(1000.0 / med, 1)}  # fmt: skip


def floor_detector(config: HomingConfig, opencv_defaults: bool = False) -> Any:
    """The detector of the plain loop: the one snapnav constructs for ``config`` (BRISK with its
    parameters, which have no budget; ORB with its ``nfeatures``), or OpenCV's default one. For
    ``fast_brisk`` and ``fast_orb``, whose corners are not an OpenCV detector, the floor is
    OpenCV's BRISK and ORB (with the same budget): the loop any homing with those descriptors
    would run."""
    f = config.features
    if f.type == "fast_brisk":
        return cv2.BRISK.create()
    if f.type == "fast_orb":
        return cv2.ORB.create() if opencv_defaults else cv2.ORB.create(nfeatures=f.max_features)
    if f.type == "brisk":
        return cv2.BRISK.create() if opencv_defaults else cv2.BRISK.create(**f.params)
    if f.type == "orb":
        if opencv_defaults:
            return cv2.ORB.create()
        kw = dict(f.params)
        if f.max_features is not None:
            kw.setdefault("nfeatures", f.max_features)
        return cv2.ORB.create(**kw)
    raise ValueError(f"no floor for {f.type}")


def _floor_params(det: Any) -> dict[str, Any]:
    if isinstance(det, cv2.ORB):
        return {"type": "orb", "nfeatures": det.getMaxFeatures(), "nlevels": det.getNLevels(),
                "scaleFactor": det.getScaleFactor(), "fastThreshold": det.getFastThreshold(),
                "scoreType": int(det.getScoreType())}  # fmt: skip
    return {"type": "brisk", "thresh": det.getThreshold(), "octaves": det.getOctaves(),
            "patternScale": det.getPatternScale()}  # fmt: skip


def run_config(
    name: str, config: HomingConfig, cases: list[Case], repeats: int, floors: dict[str, Any]
) -> dict[str, Any]:
    """Time describe + home (and each floor) per case, alternating which runs first."""
    homing = VisualHoming(cases[0].camera, config)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    targets: dict[str, View] = {}
    floor_targets: dict[tuple[str, str], NDArray[np.uint8]] = {}
    per_set: dict[str, dict[str, Any]] = {}

    def ours(c: Case) -> tuple[float, float, HomingResult, View]:
        hm = homing if c.camera is homing.camera else VisualHoming(c.camera, config)
        key = c.target_key
        if key not in targets:
            targets.clear()
            targets[key] = hm.describe(c.target, c.target_depth)  # once per snapshot, untimed
        t0 = time.perf_counter()
        view = hm.describe(c.current, c.current_depth)
        t1 = time.perf_counter()
        r = hm.home(view, targets[key])
        t2 = time.perf_counter()
        return (t1 - t0) * 1e3, (t2 - t0) * 1e3, r, view

    def floor(label: str, det: Any, c: Case) -> float:
        key = (label, c.target_key)
        if key not in floor_targets:
            floor_targets.clear()
            floor_targets[key] = det.detectAndCompute(c.target, None)[1]
        t0 = time.perf_counter()
        _, desc = det.detectAndCompute(c.current, None)
        matcher.knnMatch(desc, floor_targets[key], k=2)
        return (time.perf_counter() - t0) * 1e3

    for c in cases[:3]:  # warm up caches and allocators
        ours(c)
        for label, det in floors.items():
            floor(label, det, c)
    for rep in range(repeats):
        for i, c in enumerate(cases):
            fresh_row: dict[str, Any] = {
                "total": [], "describe": [], "home": [], "floors": {k: [] for k in floors},
                "acc": [], "features": [], "matches": [], "inliers": [],
            }  # fmt: skip
            row = per_set.setdefault(c.set, fresh_row)
            first_ours = (i + rep) % 2 == 0
            if not first_ours:
                for label, det in floors.items():
                    row["floors"][label].append(floor(label, det, c))
            td, tt, r, view = ours(c)
            if first_ours:
                for label, det in floors.items():
                    row["floors"][label].append(floor(label, det, c))
            row["total"].append(tt)
            row["describe"].append(td)
            row["home"].append(tt - td)
            if rep == 0:
                row["acc"].append(accuracy(c, r))
                row["features"].append(view.n)
                row["matches"].append(r.n_matches)
                row["inliers"].append(r.n_inliers)
    out: dict[str, Any] = {"config": _config_label(config), "sets": {}}
    for set_name, row in per_set.items():
        entry: dict[str, Any] = {
            "describe_plus_home": _stats(row["total"]),
            "describe": _stats(row["describe"]),
            "home": _stats(row["home"]),
            "features_median": float(np.median(row["features"])),
            "matches_median": float(np.median(row["matches"])),
            "inliers_median": float(np.median(row["inliers"])),
            "accuracy": _summary_accuracy(row["acc"], len(row["acc"])),
        }
        for label, ms in row["floors"].items():
            st = _stats(ms)
            entry[f"floor_{label}"] = st
            # the ratio of the medians: how much faster snapnav's typical frame is
            entry[f"ratio_to_floor_{label}"] = round(
                st["median_ms"] / entry["describe_plus_home"]["median_ms"], 3
            )
        out["sets"][set_name] = entry
    # the realistic figure: rendered pairs and repeat frames together, the photographs together
    for group, prefix in (("rendered", "rendered_"), ("photos", "photo_")):
        members = [s for s in per_set if s.startswith(prefix)]
        if not members:
            continue
        ours_ms = [t for s in members for t in per_set[s]["total"]]
        g: dict[str, Any] = {"sets": members, "describe_plus_home": _stats(ours_ms)}
        for label in floors:
            fl = [t for s in members for t in per_set[s]["floors"][label]]
            g[f"floor_{label}"] = _stats(fl)
            # frames per second over the whole group, and the smallest ratio of any set
            g[f"ratio_to_floor_{label}"] = round(float(np.sum(fl) / np.sum(ours_ms)), 3)
            g[f"ratio_to_floor_{label}_worst_set"] = min(
                out["sets"][s][f"ratio_to_floor_{label}"] for s in members
            )
        out[group] = g
    return out


def _config_label(config: HomingConfig) -> dict[str, Any]:
    f = config.features
    return {
        "features": f.type, "params": dict(f.params), "max_features": f.max_features,
        "grid": list(f.grid) if f.grid else None, "match_backend": config.match_backend,
    }  # fmt: skip


def profile_loop(config: HomingConfig, cases: list[Case], top: int = 15) -> list[str]:
    """cProfile of the describe + home loop on ``cases``: the ``top`` functions by own time."""
    homing = VisualHoming(cases[0].camera, config)
    targets: dict[str, View] = {}
    prof = cProfile.Profile()
    for c in cases:
        if c.target_key not in targets:
            targets[c.target_key] = homing.describe(c.target, c.target_depth)
        prof.enable()
        homing.home(homing.describe(c.current, c.current_depth), targets[c.target_key])
        prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return [line for line in buf.getvalue().splitlines() if line.strip()]


# -- pre-filter study --------------------------------------------------------------------------


def _rot(v: FloatArray) -> FloatArray:
    R, _ = cv2.Rodrigues(np.asarray(v, float).reshape(3, 1))
    return np.asarray(R, dtype=np.float64)


def _synthetic_case(cam: CameraModel, rng: np.random.Generator, n: int = 200,
                    outliers: float = 0.3) -> dict[str, Any]:  # fmt: skip
    """Matches between a snapshot at the origin and a current camera offset by ≤ 0.3 m, ≤ 20°."""
    P = rng.uniform([-4.0, -2.0, 1.5], [4.0, 2.0, 8.0], (n * 2, 3))
    t = rng.normal(size=3)
    t *= rng.uniform(0, 0.3) / np.linalg.norm(t)
    yaw = math.radians(rng.uniform(-20, 20))
    R = _rot(np.array([rng.normal(0, 0.02), yaw, rng.normal(0, 0.02)]))
    p_star = cam.project(P)
    Pc = (P - t) @ R
    p = cam.project(Pc)
    keep = cam.in_image(p) & cam.in_image(p_star) & (Pc[:, 2] > 0.3)
    idx = np.flatnonzero(keep)[:n]
    p, p_star, Z = p[idx], p_star[idx], Pc[idx, 2]
    p = p + rng.normal(0, 0.5, p.shape)
    m = idx.size
    bad = np.zeros(m, bool)
    bad[rng.choice(m, round(outliers * m), replace=False)] = True
    p_star = p_star.copy()
    p_star[bad] = rng.uniform([0, 0], [W - 1, H - 1], (int(bad.sum()), 2))
    return {"p": p, "p_star": p_star, "Z": Z, "outlier": bad}


def study_synthetic(trials: int, seed: int) -> dict[str, Any]:
    cam = _camera()
    rng = np.random.default_rng(seed)
    cases = [_synthetic_case(cam, rng) for _ in range(trials)]
    out: dict[str, Any] = {}
    for prefilter in ("none", "homography", "fundamental"):
        homing = VisualHoming(cam, HomingConfig(prefilter=prefilter))
        errs, prec, rec, times, fails = [], [], [], [], 0
        for c in cases:
            good = ~c["outlier"]
            clean = ibvs_twist(cam, c["p"][good], c["p_star"][good], c["Z"][good])
            t0 = time.perf_counter()
            r = homing.home_matches(c["p"], c["p_star"], c["Z"], np.ones(len(c["Z"]), bool))
            times.append((time.perf_counter() - t0) * 1e3)
            if not r.ok:
                fails += 1
                continue
            errs.append(float(np.linalg.norm(r.twist_camera - clean) / np.linalg.norm(clean)))
            # which matches were kept: find them by their current pixel
            kept = np.isin(c["p"][:, 0], r.current_uv[:, 0])
            prec.append(float((kept & good).sum() / max(kept.sum(), 1)))
            rec.append(float((kept & good).sum() / good.sum()))
        out[prefilter] = {
            "failures": fails,
            "twist_rel_error_median": round(float(np.median(errs)), 4) if errs else None,
            "twist_rel_error_p95": round(float(np.percentile(errs, 95)), 4) if errs else None,
            "inlier_precision_median": round(float(np.median(prec)), 4) if prec else None,
            "inlier_recall_median": round(float(np.median(rec)), 4) if rec else None,
            "home_ms_median": round(float(np.median(times)), 2),
        }
    return {"trials": trials, "outlier_share": 0.3, "results": out}


def study_photos(frames: int, seed: int) -> dict[str, Any]:
    cam = _camera()
    pairs = _pairs(frames, seed + 1)
    out: dict[str, Any] = {}
    for prefilter in ("none", "homography", "fundamental"):
        homing = VisualHoming(cam, HomingConfig(prefilter=prefilter))
        within, times, fails, inliers = [], [], 0, []
        snap_views: dict[int, Any] = {}
        for snap, cur, Hm in pairs:
            if id(snap) not in snap_views:
                snap_views.clear()
                snap_views[id(snap)] = homing.describe(snap)
            view = homing.describe(cur)
            t0 = time.perf_counter()
            r = homing.home(view, snap_views[id(snap)])
            times.append((time.perf_counter() - t0) * 1e3)
            if not r.ok:
                fails += 1
                continue
            # H maps snapshot → current, so snapshot pixels p* map onto current pixels p
            mapped = cv2.perspectiveTransform(r.target_uv.reshape(-1, 1, 2), Hm).reshape(-1, 2)
            err = np.linalg.norm(mapped - r.current_uv, axis=1)
            within.append(float(np.mean(err < 3.0)))
            inliers.append(r.n_inliers)
        out[prefilter] = {
            "failures": fails,
            "inliers_within_3px_median": round(float(np.median(within)), 4),
            "inliers_within_3px_min": round(float(np.min(within)), 4),
            "inliers_median": float(np.median(inliers)),
            "home_ms_median": round(float(np.median(times)), 2),
        }
    return {"pairs": len(pairs), "results": out}


def study_threshold(seed: int) -> dict[str, Any]:
    """Localization along a 30 m corridor of 3-D points (``tests/synthetic_world.py``, 85 % of
    keypoints on the fallback depth) for several RANSAC thresholds: for 12 queries offset by
    ≤ 0.1 m sideways and ≤ 0.05 rad, how far (in 10 cm nodes) the magnitude minimum lies from
    the true node."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from synthetic_world import PointWorld

    world = PointWorld(length_m=32.0, half_width_m=1.0, points_per_m2=12.0, noise_px=0.2, seed=3)
    nodes = {i: world.view(-2.0 + 0.1 * i, 0.0, 0.0) for i in range(300)}
    rng = np.random.default_rng(seed)
    queries = []
    for node in rng.choice(np.arange(50, 250), 12, replace=False):
        y, th = rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)
        queries.append((int(node), world.view(-2.0 + 0.1 * node + 0.03, y, th)))
    out: dict[str, Any] = {}
    for px, rel in ((4.0, 0.2), (10.0, 0.3), (20.0, 0.3), (30.0, 0.3), (40.0, 0.3)):
        cfg = HomingConfig(ransac_threshold_px=px, ransac_threshold_rel=rel)
        homing = VisualHoming(world.camera, cfg)
        errors = []
        for node, q in queries:
            mags = [homing.home(q, nodes[i]).magnitude for i in range(node - 40, node + 40)]
            errors.append(abs(int(np.argmin(mags)) - 40))
        out[f"{px:g}px_{rel:g}rel"] = {"max_node_error": max(errors), "sum_node_error": sum(errors)}
    return {"queries": len(queries), "results": out}


def configs() -> dict[str, HomingConfig]:
    """snapnav's default (``fast_brisk``: FAST corners, BRISK descriptors), OpenCV's BRISK
    detector (the default before it), ORB, and ORB's descriptors on the same corners (with the
    default cap of 500, with 300, and on the image reduced by 2: ORB's floor is a fast loop)."""
    return {
        "fast_brisk": HomingConfig(),
        "brisk": HomingConfig(features=FeatureConfig(type="brisk")),
        "orb": HomingConfig(features=FeatureConfig(type="orb")),
        "fast_orb": HomingConfig(features=FeatureConfig(type="fast_orb")),
        "fast_orb_300": HomingConfig(features=FeatureConfig(type="fast_orb", max_features=300)),
        "fast_orb_half": HomingConfig(
            features=FeatureConfig(type="fast_orb", params={"downscale": 2})
        ),
    }


def _floors(config: HomingConfig, with_floor: bool) -> dict[str, Any]:
    if not with_floor:
        return {}
    same = floor_detector(config)
    plain = floor_detector(config, opencv_defaults=True)
    floors = {"same_detector": same}
    if _floor_params(same) != _floor_params(plain):
        floors["opencv_defaults"] = plain
    return floors


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--floor", action="store_true", help="also time the plain OpenCV loop")
    ap.add_argument("--repeats", type=int, default=2, help="timing passes over the frames")
    ap.add_argument("--repeat-frames", type=int, default=80, help="repeat frames per sequence")
    ap.add_argument("--warped", type=int, default=6, help="warped copies per photograph")
    ap.add_argument("--near-copies", type=int, default=8, help="near copies per photograph")
    ap.add_argument("--fresh", action="store_true", help="render the sequences again")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=100, help="synthetic scenes in the study")
    ap.add_argument("--no-study", action="store_true", help="skip the pre-filter study")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of the BRISK loop")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    load0 = load_average()

    rendered, seq_info = rendered_cases(args.fresh, args.repeat_frames)
    photos, found = photo_cases(args.seed, args.warped)
    copies = near_copy_cases(args.near_copies, args.seed)
    cases = rendered + photos + copies
    report: dict[str, Any] = {
        "benchmark": "homing",
        "frame_size": [W, H],
        "sequences": seq_info,
        "photos": {"warped": list(WARPED), "near_copies": list(PHOTOS), **found},
        "sets": {s: sum(c.set == s for c in cases) for s in dict.fromkeys(c.set for c in cases)},
        "speed": {},
    }
    for name, cfg in configs().items():
        r = run_config(name, cfg, cases, args.repeats, _floors(cfg, args.floor))
        if args.floor:
            r["floors"] = {k: _floor_params(d) for k, d in _floors(cfg, True).items()}
        report["speed"][name] = r
        for set_name, e in r["sets"].items():
            s, a = e["describe_plus_home"], e["accuracy"]
            floors = "  ".join(f"{k[15:]} ×{v:.2f}" for k, v in e.items()
                               if k.startswith("ratio_to_floor_"))  # fmt: skip
            acc = ", ".join(f"{k} {v['median']:.3g}" for k, v in a.items() if isinstance(v, dict))
            print(f"{name:15s} {set_name:16s} {s['median_ms']:6.2f} ms (p95 {s['p95_ms']:6.2f}) "
                  f"{floors}  ok {a['success_rate']:.0%}, {acc}")  # fmt: skip
    if args.profile:
        prof = [c for c in rendered if c.set.startswith("rendered_pairs")]
        report["profile_brisk_rendered_pairs"] = profile_loop(configs()["fast_brisk"], prof)
        print("\n".join(report["profile_brisk_rendered_pairs"]))
    if not args.no_study:
        report["prefilter_synthetic"] = study_synthetic(args.trials, args.seed)
        report["prefilter_photos"] = study_photos(4, args.seed)
        report["ransac_threshold_corridor"] = study_threshold(args.seed)
        for study in ("prefilter_synthetic", "prefilter_photos", "ransac_threshold_corridor"):
            print(study)
            for k, v in report[study]["results"].items():
                print(f"  {k:12s} {v}")
    report["provenance"] = provenance(load0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
