# A BlueROV2-class I-AUV (urdf/bluerov2_alpha5.urdf) turns a valve on a panel
# (tpqp/maps/bluerov2_panel.bt, 0.025 m cells: a 0.05 x 0.8 x 0.7 m panel whose face is at
# x = 0.80, a valve stem 0.14 m long and 0.024 m across sticking out of it at z = 0.2, and a
# mooring post 0.08 m across at (-0.65, 0.13) in the straight approach; NED, x north).
# The vehicle passes the post (without the obstacle tasks, `--no-avoidance`, it runs into
# it), stops 0.3 m short of the stem, grasps its end with the jaw tip (`tool`, z along the
# stem) and turns it by 90 degrees about the tool's z, the axis of `wrist_roll`. The valve's
# handle ball (0.12 m) is intended contact: its cells are neither mode-2 obstacles nor judged.
# Mode cells of 0.2 / 0.05 m and a 1 m mode-2 region suit a vehicle of this size.
name: bluerov2_valve
scene: ../maps/bluerov2_panel.bt
workspace_margin: 2.0
mode_cell_size: [0.2, 0.05]
intervention_radius: 1.0
robot: {urdf: bluerov2_alpha5, valve_joint: wrist_roll}
valves:
  valve1:
    position: [0.67, 0.0, 0.2]
    handle_radius: 0.12
start: [-1.509411, 0.2, 0.109476, 0.0, 3.0, 1.5, 1.5, 0.5]
waypoints:
- name: approach
  kind: inspection
  position: [0.37, -0.0, 0.2]
  quaternion: [0.625512, 0.214516, 0.713848, 0.230518]
  speed: 0.15
  timeout: 60.0
  route: direct
- name: grasp
  kind: intervention
  position: [0.67, -0.0, 0.2]
  quaternion: [0.625512, 0.214516, 0.713848, 0.230518]
  speed: 0.05
  timeout: 60.0
  action:
    turn_valve: {angle_deg: 90, valve: valve1}
description: 'BlueROV2-class intervention: past a mooring post to a valve panel, then
  a 90 degree valve turn.'
