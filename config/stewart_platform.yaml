# Parameters of the planner node for a small six-leg motion platform, and the platform
# geometry for `jerk-planner plan-poses --platform` and `analyze`. SI units (REP 103).
#
# Geometry: the paper gives no dimensions, so this is a realistic small platform (a seat or
# instrument payload): base joints on a 0.35 m radius, platform joints on 0.25 m, each pair
# 15 deg apart, platform 0.45 m above the base joints at home (home legs 0.514 m), and
# electric actuators with +-0.10 m of stroke. The paper's Table V strokes (a few mm) are
# well inside the range; its 10 deg roll experiment needs about +-36 mm of stroke and keeps
# the inverse Jacobian's condition number below 2.7 (limit 100).
# Limits per actuator: the paper's Table IV velocity and acceleration in SI (0.385 m/s,
# 3 m/s^2), and a jerk limit of 40 m/s^3. Table IV's 4 m/s^3 cannot take the platform from
# rest into the paper's own 0.5 Hz roll experiment within its first instruction cycles
# (`jerk-planner plan-poses` reports the minimum feasible T); see README.
# Requests with more than part_size gaps are planned in parts (paper Eq. 11-12).
jerk_planner:
  ros__parameters:
    joint_names: [leg_1, leg_2, leg_3, leg_4, leg_5, leg_6]
    frame_id: base_link
    servo_period: 0.001
    mode: fixed_time
    execution_time: 4.0
    on_infeasible: extend_time
    part_size: 4
    instruction_cycle: 0.02   # the paper's 20 ms between poses of a PoseArray
    limits:
      velocity: [0.385, 0.385, 0.385, 0.385, 0.385, 0.385]
      acceleration: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
      jerk: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
    platform:
      base_radius: 0.35
      platform_radius: 0.25
      base_pair_separation: 0.2617993877991494     # 15 deg
      platform_pair_separation: 0.2617993877991494 # 15 deg
      home_height: 0.45
      stroke_min: -0.10
      stroke_max: 0.10
      max_condition: 100.0
