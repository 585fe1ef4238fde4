# Case B of the paper (Tables IV and V): six Stewart actuators, strokes in mm,
# limits in mm/s, mm/s^2, mm/s^3, time in s. The paper asks for T = 150 ms; with these
# limits that is infeasible (the jerk limit by a factor of about 39): the planner says so
# and reports the minimum feasible T. See README, "Reproducing the paper".
joint_names: [leg_1, leg_2, leg_3, leg_4, leg_5, leg_6]
waypoints:
  - [-1.5, -0.5, 1.0, 2.0, -2.5, 3.0]
  - [-0.65, 0.09, 2.30, 1.03, -3.41, 2.72]
  - [0.60, -1.55, 1.59, 1.26, -2.75, 1.85]
  - [1.40, -0.92, 2.90, 0.30, -3.67, 1.60]
limits:
  velocity: [385, 385, 385, 385, 385, 385]
  acceleration: [3000, 3000, 3000, 3000, 3000, 3000]
  jerk: [4000, 4000, 4000, 4000, 4000, 4000]
execution_time: 0.150
mode: fixed_time
