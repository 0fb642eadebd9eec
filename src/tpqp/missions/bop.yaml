# Inspection of the blowout-preventer stack, then turning valve2 on its panel.
#
# Frames: NED world (x north, y east, z down); the BOP stands on the seabed (z = +5) with its
# frame faces at |x|, |y| ~ 2.3 m and its top at z = -1. Waypoints are poses of the `tool`
# frame (jaw tip). During inspection the arm is stowed (tool pointing down, z axis = body z)
# and the vehicle faces the stack: the quaternion is a pure yaw. For the intervention the tool
# points south (-x world) into the panel on the inner side of the north face:
# R = [[0, 0, -1], [0, -1, 0], [-1, 0, 0]], quaternion (0.70710678, 0, -0.70710678, 0). At
# panel_standoff it points east (+y world): R = [[0, -1, 0], [0, 0, 1], [-1, 0, 0]], quaternion
# (-0.5, 0.5, 0.5, 0.5). The approach runs at 0.2 m/s: at the intervention speed of 0.1 m/s the
# slow-down at the post reads as a trap (0.3 m in 3 s) to the random-noise task.
name: bop
description: Eight inspection viewpoints around the BOP, then a lateral approach past the north-west post, pre-grasp, grasp and turn valve2 by 90 degrees, retreat.
scene: bop
control_period: 0.1
frame: tool
# mode-2 obstacles within 2.5 m of pre_grasp (the paper uses 2 m): the north-west post, which the
# approach passes, lies 2.2 m from it
intervention_radius: 2.5
# vehicle north of the stack facing it (yaw -pi, so that a full lap ends at +pi, inside the
# yaw range of the base joint), arm stowed
start: [9.0, 0.0, 0.3, -3.141592653589793, 0.0, 0.0, 0.0, 0.0]
defaults:
  inspection: {position_tolerance: 0.05, angle_tolerance_deg: 5.0, timeout: 120.0, speed: 0.3}
  intervention: {position_tolerance: 0.01, angle_tolerance_deg: 1.0, timeout: 90.0, speed: 0.1}
waypoints:
  - {name: north, kind: inspection, position: [5.05, 0.0, 1.0], quaternion: [0.0, 0.0, 1.0, 0.0]}
  - {name: north_east, kind: inspection, position: [3.571, 3.571, 1.0], quaternion: [0.0, 0.0, -0.9238795325112867, 0.3826834323650898]}
  - {name: east, kind: inspection, position: [0.0, 5.05, 1.0], quaternion: [0.0, 0.0, -0.7071067811865476, 0.7071067811865476]}
  - {name: south_east, kind: inspection, position: [-3.571, 3.571, 1.0], quaternion: [0.0, 0.0, -0.3826834323650898, 0.9238795325112867]}
  - {name: south, kind: inspection, position: [-5.05, 0.0, 1.0], quaternion: [0.0, 0.0, 0.0, 1.0]}
  - {name: south_west, kind: inspection, position: [-3.571, -3.571, 1.0], quaternion: [0.0, 0.0, 0.3826834323650898, 0.9238795325112867]}
  - {name: west, kind: inspection, position: [0.0, -5.05, 1.0], quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]}
  - {name: north_west, kind: inspection, position: [3.571, -3.571, 1.0], quaternion: [0.0, 0.0, 0.9238795325112867, 0.3826834323650898]}
  # the approach is a lateral pass along the north face: the tool, pointing east, starts west of
  # the north-west post in line with the face's outer side and turns south into the panel while it
  # passes the post; on the straight leg the jaw clips the post, the obstacle task holds it off
  - {name: panel_standoff, kind: inspection, position: [2.3, -3.4, 1.6257], quaternion: [-0.5, 0.5, 0.5, 0.5]}
  - {name: pre_grasp, kind: intervention, position: [2.3, 0.0, 1.6257], quaternion: [0.7071067811865476, 0.0, -0.7071067811865476, 0.0], speed: 0.2}
  - name: grasp
    kind: intervention
    position: [2.13, 0.0, 1.6257]
    quaternion: [0.7071067811865476, 0.0, -0.7071067811865476, 0.0]
    speed: 0.05
    action: {turn_valve: {angle_deg: 90.0, valve: valve2, angular_speed: 0.2}}
  - {name: retreat, kind: intervention, position: [2.6, 0.0, 1.6257], quaternion: [-0.7071067811865476, 0.0, 0.7071067811865476, 0.0], speed: 0.05}
