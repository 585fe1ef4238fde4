# Parameters of the mock_servo node, SI units (`ros2 run jerk_planner mock_servo --ros-args
# --params-file config/mock_servo.yaml`). These are the defaults; the experiment uses the
# same actuator model with these values, fixed before any comparison was made.
mock_servo:
  ros__parameters:
    servo_period: 0.001        # s, the simulated servo cycle (exact: stepped per elapsed period)
    output_dir: runs           # bags go to output_dir/bag_name (must stay inside output_dir)
    bag_name: ''               # '': the UTC start time, e.g. 20261213T194504Z (a new bag each start)
    settle_time: 0.5           # s logged after a trajectory ends
    flush_period: 0.25         # s; the most a killed servo loses from its bag
    max_command_jump: 0.001    # m; a trajectory that would jump the command more is refused
    actuator:
      motor_mass: 20.0         # kg, motor side (rotor inertia through the screw)
      load_mass: 30.0          # kg, the leg's share of the payload
      stiffness: 300000.0      # N/m, transmission (25.2 Hz motor-load resonance)
      damping: 190.0           # N s/m, transmission
      viscous_friction: 50.0   # N s/m, motor side (also the velocity feed-forward gain)
      position_gain: 200000.0  # N/m, Kp on the motor position (this and below: settable while running)
      velocity_gain: 4400.0    # N s/m, Kd on the motor velocity
      force_limit: 4000.0      # N, motor force saturation
      velocity_limit: 0.5      # m/s, motor speed saturation
