# A test hand: four fingers with 3, 4, 5 and 4 joints, couplings on two of them.
name: mixed
model: mixed.xml
fingers:
  - {name: f1, joints: [f1_yaw, f1_pitch, f1_distal], tip: {site: f1_tip, radius: 0.03}}
  - {name: f2, joints: [f2_yaw, f2_pitch, f2_middle, f2_distal], tip: {site: f2_tip, radius: 0.03}}
  - {name: f3, joints: [f3_yaw, f3_pitch, f3_roll, f3_middle, f3_distal],
     tip: {site: f3_tip, radius: 0.03}}
  - {name: f4, joints: [f4_yaw, f4_pitch, f4_middle, f4_distal], tip: {site: f4_tip, radius: 0.03}}
frame_pairs: [[f1, f3], [f2, f4]]
effort_limits: [300, 500, 400, 300, 500, 450, 400, 300, 50, 500, 450, 400, 300, 500, 450, 400]
couplings:
  - {joint: f2_distal, follows: f2_middle, ratio: 0.8}
  - {joint: f4_distal, follows: f4_middle, ratio: 1.0}
