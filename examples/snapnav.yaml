# Example snapnav configuration (a Kinect-like RGB-D camera 0.2 m ahead of and 0.3 m above
# the robot origin; all other values are the defaults). Regenerate the defaults with
# `snapnav config --default`.
#
# snapnav configuration: one file for the CLI (--config), the ROS nodes (~config) and the
# Python API (snapnav.config.load_config). Every key is optional; a missing key keeps the
# default shown here. Units are SI (m, s, rad); magnitudes are the homing-vector magnitude
# (snapnav.homing_result.homing_magnitude, metres-equivalent).

camera:
  fx: 589.3666835307065
  fy: 589.3666835307065
  cx: 319.5
  cy: 239.5
  width: 640
  height: 480
  distortion: []
  # pose of the camera on the robot (4×4, camera → robot frame)
  T_robot_camera: [[0.0, 0.0, 1.0, 0.2], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
  depth:
    # nearest valid depth (Kinect: 0.5 m).
    min_m: 0.5
    # farthest valid depth (Kinect: about 4 m).
    max_m: 4.0
    # the constant depth Z assumed for keypoints without a valid measurement.
    fallback_m: 3.0
    # factor from stored depth units to metres (1.0 for float metres, 0.001 for the uint16
    # millimetres that OpenNI and most ROS drivers publish).
    scale: 1.0

# --- NavigatorConfig ---
# `"dense"` (every frame a node, recorded commands as feed-forward, thesis 5.1.2/5.2.2) or
# `"sparse"` (few nodes, homing from node to node, 5.1.1/5.2.1).
variant: dense
# `"diff_drive"` or `"boat"`: the arbiter's last stage.
robot: diff_drive
# visual homing (`HomingConfig`).
homing:
  # λ of the control law ν = λ·J⁺·(p* − p) (eq. 4.6), 1/s.
  gain: 1.0
  # fewest matches to continue; the thesis requires more than three (4.2).
  min_matches: 4
  # fewest RANSAC inliers for a result; with 3 points per hypothesis, fewer than 6 leaves too
  # little support to tell a right twist from a lucky one.
  min_inliers: 6
  # RANSAC's stopping rule (4.2.3).
  ransac_max_iterations: 256
  ransac_confidence: 0.999
  # inlier threshold τ = max(px, rel · median displacement), see `ransac_twist`.
  ransac_threshold_px: 4.0
  ransac_threshold_rel: 0.2
  # seed of RANSAC and of the USAC pre-filter (reproducible results).
  ransac_seed: 0
  # geometric pre-filter before RANSAC: `"none"`, `"homography"` or `"fundamental"` (OpenCV USAC
  # MAGSAC++); see docs/homing.md for the measurement behind the default.
  prefilter: none
  # USAC's inlier threshold, pixels.
  prefilter_threshold_px: 3.0
  # largest condition number of the column-scaled inlier Jacobian (`jacobian_condition`) before
  # the geometry counts as degenerate.
  max_condition: 100000.0
  # smallest standard deviation of the inlier pixels along their minor axis; below it the points
  # are (nearly) collinear or coincident.
  min_spread_px: 2.0
  # ℓ of the magnitude (`homing_magnitude`).
  magnitude_length_m: 0.5
  # the detector (`FeatureConfig`).
  features:
    # a registered detector name (`detector_names`): `"brisk"` (default, thesis 4.2.2), `"orb"`,
    # `"akaze"`, `"sift"`.
    type: brisk
    # keyword arguments of the OpenCV constructor (`{"thresh": 40}` for BRISK, `{"nfeatures":
    # 1000}` for ORB, …).
    params: {}
    # keep at most this many keypoints, the strongest by detector response (None: all). ORB and
    # SIFT also get it as their own `nfeatures` budget; for BRISK and AKAZE it caps the
    # keypoints after detection, which mainly saves matching time.
    max_features: null
  # matching options (`MatchConfig`).
  match_ratio: 0.8
  cross_check: false
  match_backend: auto
# thresholds of teach, repeat, localization and recovery.
supervisor:
  # The sparse variant: few nodes, each inside the catchment area of the one before (5.1.1,
  # 5.2.1).
  sparse:
    # teach stores a new node when the magnitude to the last node exceeds this (and the sparse
    # recording on the way out during a double-checked repeat does).
    new_node_magnitude: 0.35
    # a view with fewer keypoints is never stored as a node (a black frame would break the
    # chain).
    min_node_features: 10
    # `"threshold"` (thesis 5.2.1, Vardy item 3: magnitude below `arrival_magnitude`) or
    # `"flattening"` (Vardy item 4: the time derivative of the triangle-filtered sum of
    # magnitudes below `flatten_rate`).
    arrival: flattening
    # the threshold method's arrival threshold.
    arrival_magnitude: 0.08
    # the flattening method's threshold on d/dt of the filtered ∫m dt, which has the units of a
    # magnitude.
    flatten_rate: 0.08
    # besides either method, a node counts as reached when the robot has stalled near it: over
    # the last `stall_s` seconds the magnitude fell by less than `stall_progress` and it is
    # below `stall_magnitude`. A differential-drive robot beside a node cannot remove a pure
    # lateral offset by homing on that node (thesis 7.1.1); the next node, ahead, gives it a
    # forward component to steer with. None disables the rule.
    stall_s: 2.0
    # see `stall_s` (magnitude units).
    stall_progress: 0.02
    # see `stall_s`; from this close to node k, node k+1 lies within about `new_node_magnitude +
    # stall_magnitude`.
    stall_magnitude: 0.25
    # nodes advanced from the localized start before the double check.
    double_check_after_nodes: 3
    # the double check accepts a localization this close to the expected node.
    double_check_tolerance_nodes: 1
    # how the magnitude curve is read; sparse neighbours differ a lot, so the median window is
    # short and the separation small.
    localization:
      # width (odd, ≥ 1; 1 disables) of the median filter run over the curve before taking
      # minima, so that a few spurious low magnitudes (thesis fig. 8.1) do not win. Failed
      # homings are +∞ and stay +∞ unless most of a window is finite.
      median_window: 3
      # the second candidate must be at least this many nodes from the best (0 disables the
      # test).
      min_separation_nodes: 2
      # the filtered curve between the two candidates must rise to at least `ridge_ratio ×` the
      # larger of their filtered magnitudes: a separate valley, not the slope of the best one
      # (1.0 disables the test).
      ridge_ratio: 1.25
      # after the filtered minimum is found, the raw minimum within ± this many nodes is
      # reported (None: half the median window).
      refine_radius: null
      # a best candidate whose filtered magnitude exceeds this is no localization (`inf` accepts
      # any finite one).
      max_magnitude: .inf
  # The dense variant: every frame a node, played back like a video (5.1.2, 5.2.2).
  dense:
    # playback pauses when the magnitude exceeds this **and** the homing vector points the way
    # of the recorded command (the robot lags behind).
    pause_magnitude: 0.25
    # a paused playback resumes when the magnitude falls below this (≤ `pause_magnitude`: the
    # gap is hysteresis against chattering).
    resume_magnitude: 0.15
    # a pause longer than this stops the run in LOST (the robot cannot catch up).
    pause_timeout_s: 10.0
    # after the last node's time the feed-forward ends and the robot homes on the last node
    # until the magnitude falls below this …
    finish_magnitude: 0.05
    # … or this much time has passed; then FINISHED (or, at the end of a reversal, the restart).
    finish_timeout_s: 3.0
    # nodes advanced from the localized start before the double check (thesis: 20).
    double_check_after_nodes: 20
    # the double check accepts a localization this close to the expected node.
    double_check_tolerance_nodes: 10
    # how the magnitude curve is read.
    localization:
      # width (odd, ≥ 1; 1 disables) of the median filter run over the curve before taking
      # minima, so that a few spurious low magnitudes (thesis fig. 8.1) do not win. Failed
      # homings are +∞ and stay +∞ unless most of a window is finite.
      median_window: 5
      # the second candidate must be at least this many nodes from the best (0 disables the
      # test).
      min_separation_nodes: 20
      # the filtered curve between the two candidates must rise to at least `ridge_ratio ×` the
      # larger of their filtered magnitudes: a separate valley, not the slope of the best one
      # (1.0 disables the test).
      ridge_ratio: 1.5
      # after the filtered minimum is found, the raw minimum within ± this many nodes is
      # reported (None: half the median window).
      refine_radius: null
      # a best candidate whose filtered magnitude exceeds this is no localization (`inf` accepts
      # any finite one).
      max_magnitude: .inf
  # localize again after N nodes of a localized start and recover if wrong (thesis 5.3); a
  # repeat started without localization is never double-checked.
  double_check: true
  # the double check compares against the nodes within ± this many of the expected one (None:
  # the whole map, as the thesis does).
  double_check_window_nodes: null
  # time the robot is held stopped before the double check's frame.
  double_check_settle_s: 0.3
  # homing failing without interruption for this long stops the run in LOST.
  lost_after_s: 2.0
  # ℓ weighing ω_z in the lag test's dot product of the planar parts (v_x, v_y, ℓ·ω_z) of the
  # homing vector and the recorded command; the magnitude's ℓ.
  direction_length_m: 0.5
  # the bounded event log keeps this many events.
  event_log_size: 256
# the arbiter's stages.
arbiter:
  # Sparse y-offset correction with its integral (thesis 6.1.1).
  sparse:
    # `ki = 0.1` (rad/s)/(m/s) per homing result: at the thesis's ~10 Hz snapshot rate and vy ≥
    # k1 the correction grows by 0.2 rad/s per second, reaching k2 in 1.5 s — slow enough that
    # the robot turns a few degrees before vy (which falls as it turns) is re-measured.
    ki: 0.1
    # `k1 = 0.2` m/s: one homing result can push the integral by at most ki·k1, so a single
    # outlier (homing twists spike when matches are wrong, 6.1.2) cannot swing the heading.
    k1: 0.2
    # `k2 = 0.3` rad/s: below k6 = 0.45 of theta first, so the correction alone never stops the
    # robot (cvx(0.3) = 0.989); turning towards the path must not halt driving along it.
    k2: 0.3
    # `k3 = 2.0` s/m, `k4 = 1.0`: full correction at vx ≥ 0.5 m/s (the default speed limit),
    # fading linearly to zero as vx → 0 near the snapshot, so visual homing can remove the θ
    # error before arrival (the thesis's reason 2 for scaling by vx).
    k3: 2.0
    k4: 1.0
  # Dense y-offset correction (thesis 6.2.2): `cθ ← clip(k7·vx·vy, k8)`, `ωz ← ωz + cθ`.
  dense:
    # `k7 = 3.0` rad·s/m²: at a typical 0.3 m/s with vy = 0.1 m/s (a homing gain of 1 makes vy
    # the y offset in metres per second) the robot turns towards the path at 0.09 rad/s.
    k7: 3.0
    # `k8 = 0.3` rad/s: below k6 = 0.45, for the same reason as the sparse k2.
    k8: 0.3
  # Correct theta first (thesis 6.1.3, eq. 6.1): `vx ← vx·cvx(ωz)`, `cvx(ωz) = 1 / (1 +
  # exp(k5·(|ωz| − k6)))`; thesis values k5 = 30 s/rad, k6 = 0.45 rad/s.
  theta_first:
    k5: 30.0
    k6: 0.45
  # Rate limits and absolute clipping (thesis 6.1.2) of the two controllable components.
  limits:
    max_vx_mps: 0.5
    max_wz_radps: 1.0
    max_ax_mps2: 0.5
    max_alpha_radps2: 2.0
    max_dt_s: 0.5
  # Operator dead-man, homing watchdog, dense blind driving and stop ramps (snapnav's).
  safety:
    # `operator_timeout_s = 0.5`: an operator command counts for this long after it arrived
    # (teleop nodes publish at 10–50 Hz; 0.5 s tolerates a few lost messages).
    operator_timeout_s: 0.5
    # `watchdog_s = 1.0`, `watchdog_ramp_s = 0.5`: without a successful homing result the sparse
    # command (and the dense homing term) is scaled down linearly from `watchdog_s −
    # watchdog_ramp_s` to exactly zero at `watchdog_s` after the last one — 10 snapshot periods
    # at the thesis's ~10 Hz.
    watchdog_s: 1.0
    watchdog_ramp_s: 0.5
    # `dense_blind_s = 2.0`: dense/reverse keep driving on the recorded feed-forward alone for
    # this long after the last successful homing, then ramp to zero over `stop_ramp_s` (at 0.3
    # m/s, 0.6 m driven blind).
    dense_blind_s: 2.0
    # `stop_ramp_s = 0.5`: the ramp to zero of STOP mode, of a failed sparse homing, of TEACH
    # without an operator and after dense blind driving.
    stop_ramp_s: 0.5
    # `max_stalled_ticks = 20`: if the stamps do not advance for this many consecutive calls the
    # arbiter cannot time anything, so the autonomous command is zeroed at once.
    max_stalled_ticks: 20
# the robot model's parameters (the one matching `robot` is used).
diff_drive:
  wheel_base_m: 0.4
  max_wheel_mps: 0.8
  max_wheel_accel_mps2: 3.0
boat:
  # A small surge/yaw model of a differential-thrust catamaran (thesis 7.2: thrust sets
  # acceleration, not speed). u is the surge speed (m/s), r the yaw rate (rad/s)::
  model:
    mass_kg: 30.0
    inertia_kgm2: 4.0
    thruster_separation_m: 0.8
    # d_u, N·s²/m²
    drag_surge_quad_nsm2: 20.0
    # d_u1, N·s/m
    drag_surge_lin_nsm: 5.0
    # d_r, N·m·s²
    drag_yaw_quad_nms2: 5.0
    # d_r1, N·m·s
    drag_yaw_lin_nms: 2.0
    max_thrust_n: 30.0
    max_reverse_thrust_n: 15.0
    max_thrust_rate_nps: 60.0
  surge_gain_per_s: 1.0
  yaw_gain_per_s: 2.0
# (width, height) of the grey thumbnail stored with each taught node for plots (None: none).
# Only made from `Frame` images.
thumbnail_px: [80, 60]

# --- joystick (ROS nodes, bags with a Joy topic) ---
joy:
  # index of the axis for forward speed (left stick up/down on most pads).
  axis_linear: 1
  # index of the axis for turn rate (left stick left/right).
  axis_angular: 0
  # forward speed at full stick deflection, m/s.
  scale_linear_mps: 0.5
  # turn rate at full deflection, rad/s (stick left = turn left).
  scale_angular_radps: 1.0
  # index of the button that must be held for the operator to command; -1 for none (then the
  # operator commands whenever a stick is outside the deadband).
  deadman_button: 4
  # stick deflections below this fraction (0..1) count as zero; the rest is rescaled so full
  # deflection still gives full speed.
  deadband: 0.05
