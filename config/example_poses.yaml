# A Cartesian path for `jerk-planner plan-poses config/example_poses.yaml
# --platform config/stewart_platform.yaml`: platform poses in the base frame (m, and either a
# quaternion x, y, z, w or roll/pitch/yaw in degrees), limits per actuator in m/s, m/s^2,
# m/s^3 (the paper's Table IV).
poses:
  - {position: [0.0, 0.0, 0.45], rpy_deg: [0, 0, 0]}
  - {position: [0.0, 0.0, 0.47], rpy_deg: [5, 0, 0]}
  - {position: [0.02, 0.0, 0.46], rpy_deg: [0, -4, 0]}
  - {position: [0.0, 0.01, 0.44], quaternion: [0.0, 0.0, 0.0436194, 0.9990482]}
  - {position: [0.0, 0.0, 0.45], rpy_deg: [0, 0, 0]}
limits:
  velocity: [0.385, 0.385, 0.385, 0.385, 0.385, 0.385]
  acceleration: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
  jerk: [4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
mode: fixed_time
execution_time: 4.0
