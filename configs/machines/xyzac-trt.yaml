# LinuxCNC sample configuration sim/axis/vismach/5axis/table-rotary-tilting/xyzac-trt.ini
# (linuxcnc-uspace 2.9.0~pre1, xyzac-trt-kins with sparm=identityfirst).
# Units: mm, degrees, mm/min, deg/min. See docs/conventions.md.
name: xyzac-trt
description: LinuxCNC sim xyzac-trt (table rotary/tilting, switchable kinematics)
kinematics: xyzac-trt
pivot:
  rot_point: [0, 0, 0]   # HAL x/y/z-rot-point: C-axis centre relative to machine zero
  y_offset: 20           # HAL y-offset: A-axis centre relative to the C centre
  z_offset: 10           # HAL z-offset
axes:
  # direction +1: the program value is the angle of the formulas in docs/conventions.md
  # (this build: +A = Rx(+A) of the table, +C = Rz(+C)); -1 reverses it.
  # Velocities from the INI's MAX_VELOCITY (20 mm/s, 30 deg/s); accelerations (mm/s^2,
  # deg/s^2) from its MAX_ACCELERATION, the same 300 in AXIS_X..AXIS_C and JOINT_0..JOINT_4.
  X: {min: -200, max: 200, direction: 1, feed_velocity: 1200, rapid_velocity: 1200, acceleration: 300}
  Y: {min: -100, max: 100, direction: 1, feed_velocity: 1200, rapid_velocity: 1200, acceleration: 300}
  # Z travel at the spindle gauge line (limits_at below). The sample INI's -120…120
  # is moved up by 65 mm, the chair seat's tool (35 mm cutter in a 30 mm holder), so
  # that tool's tip keeps the sample's -120…120.
  Z: {min: -55, max: 185, direction: 1, feed_velocity: 1200, rapid_velocity: 1200, acceleration: 300}
  A: {min: -100, max: 50, direction: 1, feed_velocity: 1800, rapid_velocity: 1800, acceleration: 300}
  C: {min: -36000, max: 36000, direction: 1, feed_velocity: 1800, rapid_velocity: 1800, acceleration: 300}
limits_at: gauge_line        # X Y Z limits hold for the spindle's gauge line, as LinuxCNC applies them
retract_margin: 0.5          # mm: planned retracts and links stay this far below the Z limit
preferred_a_sign: negative   # N (A <= 0) reaches 100 deg of tilt, P only 50
singularity_cone: 0.005      # deg, also the most allowed: inside it C is held (axis error <= 2 x cone = 0.01 deg)
controller:
  tcp_on: M428               # remapped in the sample INI (switchkins type 1)
  tcp_off: M429              # identity kinematics, the startup mode
  linear_decimals: 4         # output resolution 0.0001 mm
  angular_decimals: 4        # and 0.0001 deg
