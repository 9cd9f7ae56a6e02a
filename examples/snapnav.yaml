# An example snapnav configuration for a small differential-drive robot with a Kinect-like
# RGB-D camera and a gamepad. Only values that differ from the defaults are given; see every key
# with its default and meaning in `snapnav config --default` (docs/config.md).

# The camera: intrinsics from a calibration file next to this one (or leave `camera: null` to
# take them from the CameraInfo topic or the bag).
camera: camera.yaml

variant: sparse          # few nodes, homing from node to node (thesis 5.1.1 / 5.2.1)
robot: diff_drive

homing:
  features:
    type: brisk
    max_features: 500    # caps matching time on a small on-board computer

arbiter:
  limits:
    max_vx_mps: 0.3      # slower than the default 0.5 m/s indoors
    max_wz_radps: 0.8

diff_drive:
  wheel_base_m: 0.35

joy:
  deadman_button: 4      # LB on an Xbox pad with joy_node
  scale_linear_mps: 0.3
  scale_angular_radps: 0.8
