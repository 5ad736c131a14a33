<!-- tripod: a three-finger hand with three joints per finger (yaw, pitch, distal
     flexion), fingers 120 degrees apart around a raised palm; thesis-scale lengths and
     masses (1.0 / 0.8 long links, 2.5 / 1.5 mass); the gains are the thesis's carried over
     by the hand's own length and mass scales (docs/units.md).
     The worked example of docs/hands.md, described by tripod.yaml. -->
<mujoco model="tripod">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.00065625" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <default>
    <joint damping="0" armature="0"/>
    <geom contype="2" conaffinity="0" rgba="0.6 0.65 0.75 1"/>
  </default>
  <worldbody>
    <light pos="0 -5 10" dir="0 1 -2"/>
    <camera name="front" pos="0 -7 4" xyaxes="1 0 0 0 0.5 1"/>
    <body name="palm" pos="0 0 0.5">
      <geom name="palm" type="cylinder" size="0.85 0.05" pos="0 0 -0.1" contype="0" rgba="0.4 0.4 0.45 1"/>
      <body name="f1_base" pos="0.000000 0.700000 0" quat="0.707106781 0 0 0.707106781">
        <joint name="f1_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
        <body name="f1_proximal">
          <joint name="f1_pitch" axis="0 -1 0" range="-0.5 1.8"/>
          <geom name="f1_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.05" mass="2.5"/>
          <body name="f1_distal" pos="0 0 1.0">
            <joint name="f1_distal" axis="0 -1 0" range="-0.3 2.4"/>
            <geom name="f1_distal" type="capsule" fromto="0 0 0 0 0 0.8" size="0.04" mass="1.5"/>
            <site name="f1_tip" pos="0 0 0.8" size="0.02" rgba="1 0.2 0.2 1"/>
          </body>
        </body>
      </body>
      <body name="f2_base" pos="-0.606218 -0.350000 0" quat="-0.258819045 0 0 0.965925826">
        <joint name="f2_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
        <body name="f2_proximal">
          <joint name="f2_pitch" axis="0 -1 0" range="-0.5 1.8"/>
          <geom name="f2_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.05" mass="2.5"/>
          <body name="f2_distal" pos="0 0 1.0">
            <joint name="f2_distal" axis="0 -1 0" range="-0.3 2.4"/>
            <geom name="f2_distal" type="capsule" fromto="0 0 0 0 0 0.8" size="0.04" mass="1.5"/>
          </body>
        </body>
      </body>
      <body name="f3_base" pos="0.606218 -0.350000 0" quat="-0.965925826 0 0 0.258819045">
        <joint name="f3_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
        <body name="f3_proximal">
          <joint name="f3_pitch" axis="0 -1 0" range="-0.5 1.8"/>
          <geom name="f3_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.05" mass="2.5"/>
          <body name="f3_distal" pos="0 0 1.0">
            <joint name="f3_distal" axis="0 -1 0" range="-0.3 2.4"/>
            <geom name="f3_distal" type="capsule" fromto="0 0 0 0 0 0.8" size="0.04" mass="1.5"/>
            <site name="f3_tip" pos="0 0 0.8" size="0.02" rgba="1 0.2 0.2 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- the model's own position servos: the simulator replaces them by torque motors -->
    <position name="f1_yaw_servo" joint="f1_yaw" kp="10"/>
  </actuator>
</mujoco>
