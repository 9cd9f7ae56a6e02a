# A CameraInfo calibration file as ROS's camera_calibration writes it, plus snapnav's extras.
# Use it from a configuration file with `camera: camera.yaml` (relative to that file).
image_width: 640
image_height: 480
camera_name: kinect_rgb
camera_matrix:
  rows: 3
  cols: 3
  data: [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [525.0, 0.0, 319.5, 0.0, 0.0, 525.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
# snapnav's extras: where the camera sits on the robot (x forward, y left, z up, metres), its
# downward tilt, and which depths to trust (uint16 depth images in millimetres: scale 0.001).
camera_offset_m: [0.2, 0.0, 0.3]
camera_pitch_down_rad: 0.0
depth: {min_m: 0.5, max_m: 4.0, fallback_m: 3.0, scale: 0.001}
