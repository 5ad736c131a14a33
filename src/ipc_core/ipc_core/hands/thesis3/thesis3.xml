<mujoco model="thesis_hand3">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.00065625" gravity="0.0 0.0 -9.81" cone="elliptic" integrator="implicitfast" noslip_iterations="10" />
  <visual>
    <global offwidth="1280" offheight="960" />
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" />
  </visual>
  <default>
    <joint damping="0.0" armature="0.0" />
    <geom solref="0.004 1.0" solimp="0.95 0.99 0.001" />
  </default>
  <worldbody>
    <light pos="0.0 -5.15 10.3" dir="0.0 1.0 -2.0" />
    <camera name="front" pos="0.0 -8.24 4.635000000000001" xyaxes="1 0 0 0 0.5 1" />
    <camera name="top" pos="0.0 0.0 9.270000000000001" xyaxes="1 0 0 0 1 0" />
    <geom name="palm" type="cylinder" size="0.8292767933567174 0.0618" pos="0.0 0.0 -0.10300000000000001" contype="0" conaffinity="0" rgba="0.4 0.4 0.45 1" />
    <body name="finger1_base" pos="-0.7 0.0 0.0" quat="6.123233995736766e-17 0.0 0.0 1.0">
      <body name="finger1_abduction">
        <joint name="finger1_joint1" type="hinge" axis="0 0 1" range="-1.6 1.6" />
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.2000000000000005e-05 3.2000000000000005e-05 3.2000000000000005e-05" />
        <body name="finger1_link1" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="finger1_joint2" type="hinge" axis="0 0 1" range="0.0 2.6" />
          <geom name="finger1_link1" type="capsule" fromto="0.0 0.0 0.0 1.0 0.0 0.0" size="0.04" mass="2.49" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
          <body name="finger1_link2" pos="1.0 0.0 0.0">
            <joint name="finger1_joint3" type="hinge" axis="0 0 1" range="-0.3 1.8" />
            <geom name="finger1_link2" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.04" mass="1.25" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
            <body name="finger1_link3" pos="0.53 0.0 0.0">
              <joint name="finger1_joint4" type="hinge" axis="0 0 1" range="-0.3 1.8" />
              <geom name="finger1_link3" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.02" mass="1.25" contype="2" conaffinity="0" rgba="0.85 0.7 0.5 1" />
              <site name="finger1_tip" pos="0.53 0.0 0.0" size="0.01" rgba="1 0.2 0.2 1" />
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="finger2_base" pos="0.6 -0.4 0.0" quat="0.9570920264890529 0.0 0.0 -0.2897841486884301">
      <body name="finger2_abduction">
        <joint name="finger2_joint1" type="hinge" axis="0 0 1" range="-1.6 1.6" />
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.2000000000000005e-05 3.2000000000000005e-05 3.2000000000000005e-05" />
        <body name="finger2_link1" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="finger2_joint2" type="hinge" axis="0 0 1" range="0.0 2.6" />
          <geom name="finger2_link1" type="capsule" fromto="0.0 0.0 0.0 1.0 0.0 0.0" size="0.04" mass="2.49" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
          <body name="finger2_link2" pos="1.0 0.0 0.0">
            <joint name="finger2_joint3" type="hinge" axis="0 0 1" range="-0.3 1.8" />
            <geom name="finger2_link2" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.04" mass="1.25" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
            <body name="finger2_link3" pos="0.53 0.0 0.0">
              <joint name="finger2_joint4" type="hinge" axis="0 0 1" range="-0.3 1.8" />
              <geom name="finger2_link3" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.02" mass="1.25" contype="2" conaffinity="0" rgba="0.85 0.7 0.5 1" />
              <site name="finger2_tip" pos="0.53 0.0 0.0" size="0.01" rgba="1 0.2 0.2 1" />
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="finger3_base" pos="0.7 0.0 0.0" quat="1.0 0.0 0.0 0.0">
      <body name="finger3_abduction">
        <joint name="finger3_joint1" type="hinge" axis="0 0 1" range="-1.6 1.6" />
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.2000000000000005e-05 3.2000000000000005e-05 3.2000000000000005e-05" />
        <body name="finger3_link1" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="finger3_joint2" type="hinge" axis="0 0 1" range="0.0 2.6" />
          <geom name="finger3_link1" type="capsule" fromto="0.0 0.0 0.0 1.0 0.0 0.0" size="0.04" mass="2.49" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
          <body name="finger3_link2" pos="1.0 0.0 0.0">
            <joint name="finger3_joint3" type="hinge" axis="0 0 1" range="-0.3 1.8" />
            <geom name="finger3_link2" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.04" mass="1.25" contype="2" conaffinity="0" rgba="0.75 0.6 0.45 1" />
            <body name="finger3_link3" pos="0.53 0.0 0.0">
              <joint name="finger3_joint4" type="hinge" axis="0 0 1" range="-0.3 1.8" />
              <geom name="finger3_link3" type="capsule" fromto="0.0 0.0 0.0 0.53 0.0 0.0" size="0.02" mass="1.25" contype="2" conaffinity="0" rgba="0.85 0.7 0.5 1" />
              <site name="finger3_tip" pos="0.53 0.0 0.0" size="0.01" rgba="1 0.2 0.2 1" />
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
