<!-- A test hand of four fingers with 3, 4, 5 and 4 joints (thesis scale): the joint
     layout of tests/unit/test_hand_file.py and test_third_hand.py. -->
<mujoco model="mixed">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.00065625" integrator="implicitfast"/>
  <default>
    <geom contype="2" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="f1_base" pos="-0.7 0.0 0" quat="6.123233995736766e-17 0 0 1.0">
      <joint name="f1_yaw" axis="0 0 1" range="-1.0 1.0"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
      <body name="f1_proximal">
          <joint name="f1_pitch" axis="0 -1 0" range="-0.6 2.0"/>
          <geom name="f1_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.04" mass="2.5"/>
          <body name="f1_distal" pos="0 0 1.0">
            <joint name="f1_distal" axis="0 -1 0" range="-0.3 2.4"/>
            <geom name="f1_distal" type="capsule" fromto="0 0 0 0 0 0.8" size="0.03" mass="1.5"/>
            <site name="f1_tip" pos="0 0 0.8" size="0.01"/>
          </body>
      </body>
    </body>
    <body name="f2_base" pos="0.6 -0.4 0" quat="0.9570920264890529 0 0 -0.2897841486884301">
      <joint name="f2_yaw" axis="0 0 1" range="-1.0 1.0"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
      <body name="f2_proximal">
          <joint name="f2_pitch" axis="0 -1 0" range="-0.6 2.0"/>
          <geom name="f2_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.04" mass="2.5"/>
          <body name="f2_middle" pos="0 0 1.0">
            <joint name="f2_middle" axis="0 -1 0" range="-0.3 2.2"/>
            <geom name="f2_middle" type="capsule" fromto="0 0 0 0 0 0.5" size="0.04" mass="1.25"/>
            <body name="f2_distal" pos="0 0 0.5">
              <joint name="f2_distal" axis="0 -1 0" range="-0.3 2.2"/>
              <geom name="f2_distal" type="capsule" fromto="0 0 0 0 0 0.5" size="0.03" mass="1.25"/>
              <site name="f2_tip" pos="0 0 0.5" size="0.01"/>
            </body>
          </body>
      </body>
    </body>
    <body name="f3_base" pos="0.7 0.0 0" quat="1.0 0 0 0.0">
      <joint name="f3_yaw" axis="0 0 1" range="-1.0 1.0"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
      <body name="f3_proximal">
          <joint name="f3_pitch" axis="0 -1 0" range="-0.6 2.0"/>
          <joint name="f3_roll" axis="0 0 1" range="-0.5 0.5"/>
          <geom name="f3_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.04" mass="2.5"/>
          <body name="f3_middle" pos="0 0 1.0">
            <joint name="f3_middle" axis="0 -1 0" range="-0.3 2.2"/>
            <geom name="f3_middle" type="capsule" fromto="0 0 0 0 0 0.5" size="0.04" mass="1.25"/>
            <body name="f3_distal" pos="0 0 0.5">
              <joint name="f3_distal" axis="0 -1 0" range="-0.3 2.2"/>
              <geom name="f3_distal" type="capsule" fromto="0 0 0 0 0 0.5" size="0.03" mass="1.25"/>
              <site name="f3_tip" pos="0 0 0.5" size="0.01"/>
            </body>
          </body>
      </body>
    </body>
    <body name="f4_base" pos="0.6 0.4 0" quat="0.9570920264890529 0 0 0.2897841486884301">
      <joint name="f4_yaw" axis="0 0 1" range="-1.0 1.0"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
      <body name="f4_proximal">
          <joint name="f4_pitch" axis="0 -1 0" range="-0.6 2.0"/>
          <geom name="f4_proximal" type="capsule" fromto="0 0 0 0 0 1.0" size="0.04" mass="2.5"/>
          <body name="f4_middle" pos="0 0 1.0">
            <joint name="f4_middle" axis="0 -1 0" range="-0.3 2.2"/>
            <geom name="f4_middle" type="capsule" fromto="0 0 0 0 0 0.5" size="0.04" mass="1.25"/>
            <body name="f4_distal" pos="0 0 0.5">
              <joint name="f4_distal" axis="0 -1 0" range="-0.3 2.2"/>
              <geom name="f4_distal" type="capsule" fromto="0 0 0 0 0 0.5" size="0.03" mass="1.25"/>
              <site name="f4_tip" pos="0 0 0.5" size="0.01"/>
            </body>
          </body>
      </body>
    </body>
  </worldbody>
</mujoco>
