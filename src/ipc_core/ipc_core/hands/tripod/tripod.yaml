# The tripod hand (docs/hands.md's worked example): three fingers of three joints each.
name: tripod
model: tripod.xml
palm: palm                 # the controller's world frame (the palm body sits 0.5 above the model's origin)
fingers:
  - name: f1
    joints: [f1_yaw, f1_pitch, f1_distal]
    tip: {site: f1_tip, radius: 0.04}
  - name: f2
    joints: [f2_yaw, f2_pitch, f2_distal]
    tip: {body: f2_distal, offset: [0.0, 0.0, 0.8], radius: 0.04}
  - name: f3
    joints: [f3_yaw, f3_pitch, f3_distal]
    tip: {site: f3_tip, radius: 0.04}
frame_pairs: [[f1, f2], [f1, f3]]
effort_limits: {f1_yaw: 300.0, f1_pitch: 500.0, f1_distal: 400.0,
                f2_yaw: 300.0, f2_pitch: 500.0, f2_distal: 400.0,
                f3_yaw: 300.0, f3_pitch: 500.0, f3_distal: 400.0}
object: {shape: sphere, size: [0.27], mass: 0.8}
units: {length: 1.0, name: thesis length unit}
