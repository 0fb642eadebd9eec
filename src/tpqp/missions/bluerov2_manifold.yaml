# A BlueROV2-class I-AUV (urdf/bluerov2_alpha5.urdf) inspects a small subsea manifold
# (tpqp/maps/bluerov2_manifold.bt, 0.05 m cells: a 3 x 2 m seabed plate at z = 1.0, a 0.6 x 0.4 x
# 0.3 m block on it and a wellhead stem 0.12 m across on the block, up to z = 0.2, at the
# origin; NED, x north). The first leg, south to north, crosses the stem at the vehicle's
# depth: without the obstacle tasks (`--no-avoidance`) the vehicle runs into it; with them it
# slides past. The second leg turns east to look at the structure from its west side. Mode-1 cells of 0.2 m (the GIRONA 500's 0.96 m
# would swallow a structure of this size). Waypoints are `tool` poses, written from the tool's
# placement at the listed base poses with the arm at its start posture.
name: bluerov2_manifold
scene: ../maps/bluerov2_manifold.bt
workspace_margin: 3.0
mode_cell_size: [0.2, 0.05]
robot: {urdf: bluerov2_alpha5}
start: [-1.3, 0.3, 0.3, 0.0, 3.0, 1.5, 1.5, 0.5]
waypoints:
- name: north_side
  kind: inspection
  position: [1.679411, -0.391373, 0.390524]
  quaternion: [0.625512, 0.214516, 0.713848, 0.230518]
  speed: 0.2
  timeout: 90.0
  route: direct
- name: west_side
  kind: inspection
  position: [0.091373, -0.320589, 0.390524]
  quaternion: [-0.290618, -0.593989, -0.667768, 0.341766]
  speed: 0.2
  timeout: 90.0
  route: direct
description: 'BlueROV2-class inspection: past a small subsea manifold, then a look at it
  from its west side.'
