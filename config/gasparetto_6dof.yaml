# Case A of the paper (Tables I and II; data of Gasparetto and Zanotto 2008).
# A 6-joint arm in degrees: limits in deg/s, deg/s^2, deg/s^3, time in s.
# Four real via points; the planner adds the two virtual knots (2nd and 5th of 6).
joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
waypoints:
  - [-10, 20, 15, 150, 30, 120]
  - [60, 50, 100, 100, 110, 60]
  - [20, 120, -10, 40, 90, 100]
  - [55, 35, 30, 10, 70, 25]
limits:
  velocity: [100, 95, 100, 150, 130, 110]
  acceleration: [60, 60, 75, 70, 90, 80]
  jerk: [60, 66, 85, 70, 75, 70]
execution_time: 9.1
mode: fixed_time
