# A concave obstacle between start and goal: a U-shaped cul-de-sac open towards the start
# (scene "trap": mouth at x = 0, back wall at x ~ 4.2, walls at |y| ~ 2.2, |z| ~ 2.2).
# The straight line to the goal runs into the cup; pure obstacle avoidance stops at its back
# wall (a local minimum). The random-noise task, enabled when the robot is trapped, is what
# lets it out. Waypoints are `tool` poses; the vehicle faces the goal (yaw 0), arm stowed.
name: trap
description: Reach a goal behind a U-shaped cul-de-sac; needs the random-noise escape task.
scene: trap
control_period: 0.1
frame: tool
start: [-6.18, 0.0, -0.79, 0.0, 0.0, 0.0, 0.0, 0.0]
waypoints:
  - name: goal
    kind: inspection
    position: [9.5, 0.0, 0.0]
    quaternion: [0.0, 0.0, 0.0, 1.0]
    speed: 0.3
    timeout: 400.0
    # the straight leg into the cup is the point of this mission (the random-noise escape); a
    # planned route (`--route auto`) would go around the cup instead
    route: direct
