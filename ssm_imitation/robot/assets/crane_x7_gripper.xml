<!--
  CRANE-X7 one-motor two-finger gripper (axis 8) from primitive geometry and the published numbers (RT Corporation, ROBOTIS datasheets).
  Finger A (driven, XM430-W350 in the gripper base) pivots at (-0.012, 0, 0.024) about -Y; finger B
  pivots at (+0.012, 0, 0.024) about +Y and mimics A through an equality constraint (multiplier 1).
  0 rad = closed, +pi/2 = fully open. The root body is mounted on the arm's "right_hand" (link 7
  frame), and carries no mass: link 7's published inertia (it is the gripper base) is in the arm.
  Finger inertials ("rot X 90°" in the CSV) are rotated into the joint frame.
  Pads: capsules along Y whose inner surfaces meet at 0 rad; pad centre at 0.056 m from the pivot
  gives fingertip gaps of 39 / 58 / 84 / 105 mm at 20 / 30 / 45 / 60 degrees.
  Each collision geom (group 0) has a visual copy (group 1, no contact, no mass), as robosuite
  expects: its renderers show group 1.
  Friction: the servo's 0.8 N*m Coulomb friction is on axis 8 (finger A); the mimic linkage's
  friction is lumped into it (finger B has none), so about 1 N*m closes the gripper.
-->
<mujoco model="crane_x7_gripper">
  <compiler angle="radian" autolimits="true"/>

  <worldbody>
    <body name="gripper_base" pos="0 0 0">
      <geom name="gripper_housing" type="box" pos="0 0 0.0135" size="0.017 0.023 0.0055" mass="0" rgba="0.15 0.15 0.16 1"/>
      <geom name="gripper_housing_vis" type="box" pos="0 0 0.0135" size="0.017 0.023 0.0055" rgba="0.15 0.15 0.16 1" group="1" contype="0" conaffinity="0" mass="0"/>

      <!-- axis 8: finger A (driven) -->
      <body name="finger_a" pos="-0.012 0 0.024">
        <inertial pos="-0.002647 -0.003541 0.026904" mass="0.0158"
                  fullinertia="1.006e-05 6.24e-06 4.955e-06 9.9e-08 -1.97e-07 -5.37e-07"/>
        <joint name="finger_a" type="hinge" range="-0.0873 1.5708" axis="0 -1 0" frictionloss="0.8" armature="0.012496" damping="0"/>
        <geom name="finger_a_link" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.006 0.004 0 0.046" size="0.004"/>
        <geom name="finger_a_link_vis" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.006 0.004 0 0.046" size="0.004" group="1" contype="0" conaffinity="0" mass="0"/>
        <geom name="finger_a_pad" type="capsule" condim="4" friction="1.0 0.01 0.0001" rgba="0.2 0.2 0.25 1" fromto="0.008 -0.011 0.056 0.008 0.011 0.056" size="0.004"/>
        <geom name="finger_a_pad_vis" type="capsule" rgba="0.2 0.2 0.25 1" fromto="0.008 -0.011 0.056 0.008 0.011 0.056" size="0.004" group="1" contype="0" conaffinity="0" mass="0"/>
      </body>

      <!-- finger B: mimic of A (no motor) -->
      <body name="finger_b" pos="0.012 0 0.024">
        <inertial pos="0.003008 -0.002845 0.030851" mass="0.0139"
                  fullinertia="7.484e-06 4.373e-06 4.089e-06 -6.3e-08 3.61e-07 -2.28e-07"/>
        <joint name="finger_b" type="hinge" range="-0.0873 1.5708" axis="0 1 0" frictionloss="0" armature="1e-4" damping="0"/>
        <geom name="finger_b_link" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.006 -0.004 0 0.046" size="0.004"/>
        <geom name="finger_b_link_vis" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.006 -0.004 0 0.046" size="0.004" group="1" contype="0" conaffinity="0" mass="0"/>
        <geom name="finger_b_pad" type="capsule" condim="4" friction="1.0 0.01 0.0001" rgba="0.2 0.2 0.25 1" fromto="-0.008 -0.011 0.056 -0.008 0.011 0.056" size="0.004"/>
        <geom name="finger_b_pad_vis" type="capsule" rgba="0.2 0.2 0.25 1" fromto="-0.008 -0.011 0.056 -0.008 0.011 0.056" size="0.004" group="1" contype="0" conaffinity="0" mass="0"/>
      </body>

      <!-- robosuite's standard end-effector frame: between the pads, z out of the hand -->
      <body name="eef" pos="0 0 0.080">
        <site name="grip_site" pos="0 0 0" size="0.01 0.01 0.01" rgba="1 0 0 0.5" type="sphere" group="1"/>
        <site name="ee_x" pos="0.1 0 0" size="0.005 .1" quat="0.707105 0 0.707108 0" rgba="1 0 0 0" type="cylinder" group="1"/>
        <site name="ee_y" pos="0 0.1 0" size="0.005 .1" quat="0.707105 0.707108 0 0" rgba="0 1 0 0" type="cylinder" group="1"/>
        <site name="ee_z" pos="0 0 0.1" size="0.005 .1" quat="1 0 0 0" rgba="0 0 1 0" type="cylinder" group="1"/>
        <site name="grip_site_cylinder" pos="0 0 0" size="0.005 10" rgba="0 1 0 0.3" type="cylinder" group="1"/>
        <site name="ft_frame" pos="0 0 0" size="0.01 0.01 0.01" rgba="1 0 0 1" type="sphere" group="1"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="finger_mimic" joint1="finger_b" joint2="finger_a" polycoef="0 1 0 0 0" solref="0.004 1"/>
  </equality>

  <actuator>
    <motor name="torq_finger" joint="finger_a" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
  </actuator>

  <sensor>
    <force name="force_ee" site="ft_frame"/>
    <torque name="torque_ee" site="ft_frame"/>
  </sensor>
</mujoco>
