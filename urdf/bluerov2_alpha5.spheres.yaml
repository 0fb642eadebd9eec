# Safety spheres of bluerov2_alpha5 (bluerov2_alpha5.urdf), fitted by `tpqp spheres fit`
# (--mode1 2+1 --mode2 9+2 --exempt jaw, base planar4, the default resolution).
# Every point of every collision body lies inside the mode's spheres for every configuration
# within the joint limits (mode 2 leaves the exempt frames out).
robot: bluerov2_alpha5
exempt: [jaw]
modes:
  1:
    - {name: vehicle_0, frame: base_link, offset: [-0.022, 0.012, -0.047], radius: 0.333}
    - {name: vehicle_1, frame: base_link, offset: [0.168, -0.060, 0.013], radius: 0.270}
    - {name: arm, frame: alpha_link2, offset: [0.145, 0.040, 0.000], radius: 0.259}
  2:
    - {name: vehicle_0, frame: base_link, offset: [-0.020, -0.042, 0.021], radius: 0.177}
    - {name: vehicle_1, frame: base_link, offset: [0.247, -0.120, 0.060], radius: 0.104}
    - {name: vehicle_2, frame: base_link, offset: [0.189, -0.015, -0.106], radius: 0.040}
    - {name: vehicle_3, frame: base_link, offset: [0.119, 0.126, -0.014], radius: 0.192}
    - {name: vehicle_4, frame: base_link, offset: [-0.149, -0.136, -0.025], radius: 0.183}
    - {name: vehicle_5, frame: base_link, offset: [0.109, -0.138, -0.021], radius: 0.180}
    - {name: vehicle_6, frame: base_link, offset: [-0.114, 0.124, -0.013], radius: 0.195}
    - {name: vehicle_7, frame: base_link, offset: [0.306, -0.133, 0.026], radius: 0.011}
    - {name: vehicle_8, frame: base_link, offset: [0.306, -0.086, 0.048], radius: 0.010}
    - {name: arm_upper, frame: alpha_link2, offset: [0.084, 0.020, 0.000], radius: 0.098}
    - {name: arm_wrist, frame: alpha_link3, offset: [0.010, -0.079, 0.000], radius: 0.111}
fit:
  mode1_margins_mm: [8.77, 8.77, 5.61]
  mode1_volume_m3: 0.3099
  mode1_vehicle_volume_m3: 0.23712
  mode2_margins_mm: [8.77, 8.77, 8.77, 8.77, 8.77, 8.77, 8.77, 8.77, 8.77, 4.33, 4.75]
  mode2_volume_m3: 0.1487
  mode2_vehicle_volume_m3: 0.13902
  vehicle_volume_ratio_mode2_over_mode1: 0.586
  collision_volume_m3: 0.02564
