# Inspection around a real OctoMap: the 0.1 m map of the public iauv_demo (MIT, see
# ../maps/iauv_testmap.LICENSE), read from its .bt file. The structure is a wall 6.9 m long
# (x from -3.1 to 3.8) on the plane y ~ 3.9, 3 m high (z from -4.5 to -1.5; NED, z down), with
# a sloping face on its top that reaches out to y = 2.2. At 0.1 m the obstacle cells of the
# paper's sizes are 0.8 m (depth 13, mode 1) and 0.1 m (depth 16, mode 2).
#
# Waypoints are poses of the `tool` frame with the arm stowed: the tool is 1.18 m ahead of the
# vehicle centre and 0.79 m below it, and the quaternion is a pure yaw that faces the wall. The
# vehicle inspects the sloping face from two viewpoints, rounds the west end, inspects the back
# of the wall from two viewpoints, and ends looking at the east end; the legs between
# viewpoints stay clear of the structure.
name: iauv_testmap
description: Six inspection viewpoints around the wall of the iauv_demo test map (0.1 m OctoMap read from a .bt file).
scene: ../maps/iauv_testmap.bt
control_period: 0.1
frame: tool
# vehicle 4 m in front of the sloping face, facing it (yaw +pi/2: east), arm stowed
start: [0.0, -2.0, -3.3, 1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
defaults:
  inspection: {position_tolerance: 0.05, angle_tolerance_deg: 5.0, timeout: 120.0, speed: 0.3}
waypoints:
  - {name: front_east, kind: inspection, position: [2.0, 1.0, -2.5], quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]}
  - {name: front_west, kind: inspection, position: [-2.0, 1.0, -2.5], quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]}
  - {name: west_end, kind: inspection, position: [-5.5, 3.2, -2.5], quaternion: [0.0, 0.0, 0.0, 1.0]}
  - {name: back_west, kind: inspection, position: [-2.0, 6.0, -2.5], quaternion: [0.0, 0.0, -0.7071067811865476, 0.7071067811865476]}
  - {name: back_east, kind: inspection, position: [2.0, 6.0, -2.5], quaternion: [0.0, 0.0, -0.7071067811865476, 0.7071067811865476]}
  - {name: east_end, kind: inspection, position: [6.0, 3.2, -2.5], quaternion: [0.0, 0.0, 1.0, 0.0]}
