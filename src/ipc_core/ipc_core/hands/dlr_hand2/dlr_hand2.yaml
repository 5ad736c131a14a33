# dlr_hand2: written by `python -m ipc_core.model.dh_hand_files` from its DH
# description (ipc_core.model.hand_description); do not edit by hand.
name: dlr_hand2
model: dlr_hand2.xml
palm: world
fingers:
  - name: finger1
    joints: [finger1_joint1, finger1_joint2, finger1_joint3, finger1_joint4]
    tip: {site: finger1_tip, radius: 0.0015}
  - name: finger2
    joints: [finger2_joint1, finger2_joint2, finger2_joint3, finger2_joint4]
    tip: {site: finger2_tip, radius: 0.0015}
  - name: finger3
    joints: [finger3_joint1, finger3_joint2, finger3_joint3, finger3_joint4]
    tip: {site: finger3_tip, radius: 0.0015}
  - name: finger4
    joints: [finger4_joint1, finger4_joint2, finger4_joint3, finger4_joint4]
    tip: {site: finger4_tip, radius: 0.0015}
frame_pairs: [[finger1, finger3], [finger2, finger4]]
effort_limits: 4.65
couplings:
  - {joint: finger1_joint3, follows: finger1_joint4, ratio: 1.0}
  - {joint: finger2_joint3, follows: finger2_joint4, ratio: 1.0}
  - {joint: finger3_joint3, follows: finger3_joint4, ratio: 1.0}
  - {joint: finger4_joint3, follows: finger4_joint4, ratio: 1.0}
object: {shape: sphere, size: [0.02025], mass: 0.06, friction: 1.0}
units: {length: 0.075, name: m}
