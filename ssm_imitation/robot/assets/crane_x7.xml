<!--
  CRANE-X7 arm (axes 1-7) from primitive geometry and the published numbers
  (link/servo table of rt-net/crane_x7_ros, ROBOTIS servo datasheets).
  No vendor mesh or XML is used. Units: m, kg, kg*m^2, rad, N*m.

  Frames: the root body "base" is the mounting surface; the arm points straight up at q = 0.
  Inertials of the links the CSV marks "rot X 90°" (links 2, 4, 6) are stated in the joint frame:
  CoM and inertia rotated by R_x(+90°) (csv y -> joint z, csv z -> joint -y).
  Armature = gear^2 * rotor inertia (rotor 1e-7 kg*m^2 for XM430-W350, 2e-7 for XM540-W270):
  353.5^2 * 1e-7 = 0.012496, 272.5^2 * 2e-7 = 0.014851.
  Coulomb friction 0.2 N*m per arm joint (frictionloss); no viscous damping (not published).
  Each collision geom (group 0) has a visual copy (group 1, no contact, no mass), as robosuite
  expects: its renderers show group 1.
  Joint attributes are written on each joint (not in a default class): robosuite's RobotModel
  overwrites frictionloss / damping / armature that are not set on the element itself.
  Torque limits = servo stall torque at 12 V: 4.1 N*m (XM430), 10.6 N*m (XM540, axis 2).
  The gripper (finger A = axis 8, finger B mimic) is ssm_imitation/robot/assets/crane_x7_gripper.xml,
  attached by robosuite to body "right_hand".
-->
<mujoco model="crane_x7">
  <compiler angle="radian" autolimits="true"/>

  <worldbody>
    <body name="base" pos="0 0 0">
      <camera mode="fixed" name="robotview" pos="1.0 0 0.45" quat="0.653 0.271 0.271 0.653"/>
      <site name="right_center" pos="0 0 0.041" size="0.01" rgba="1 0.3 0.3 1" group="2"/>
      <!-- base link (fixed): 0.005 m plate, shoulder base on it; CSV CoM is from the plate top (+0.005) -->
      <inertial pos="-0.006734 -0.000001 0.022921" mass="0.388"
                fullinertia="3.248e-4 4.830e-4 5.856e-4 1.2e-9 -4.712e-5 1.9e-8"/>
      <geom rgba="0.82 0.82 0.84 1" name="base_plate" type="box" pos="0 0 0.0025" size="0.045 0.045 0.0025"/>
      <geom name="base_plate_vis" rgba="0.82 0.82 0.84 1" type="box" pos="0 0 0.0025" size="0.045 0.045 0.0025" group="1" contype="0" conaffinity="0" mass="0"/>
      <geom name="base_body" rgba="0.15 0.15 0.16 1" type="cylinder" pos="0 0 0.023" size="0.03 0.018"/>
      <geom name="base_body_vis" rgba="0.15 0.15 0.16 1" type="cylinder" pos="0 0 0.023" size="0.03 0.018" group="1" contype="0" conaffinity="0" mass="0"/>

      <!-- axis 1: shoulder pan, XM430-W350 -->
      <body name="link1" pos="0 0 0.041">
        <inertial pos="0.000243 -0.000105 0.046950" mass="0.253"
                  fullinertia="1.787e-4 1.763e-4 8.959e-5 -7.3e-8 8.89e-7 6.23e-7"/>
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.7402 2.7402" armature="0.012496" frictionloss="0.2" damping="0"/>
        <geom name="link1_servo" rgba="0.15 0.15 0.16 1" type="box" pos="0 0 0.025" size="0.017 0.023 0.022"/>
        <geom name="link1_servo_vis" rgba="0.15 0.15 0.16 1" type="box" pos="0 0 0.025" size="0.017 0.023 0.022" group="1" contype="0" conaffinity="0" mass="0"/>

        <!-- axis 2: shoulder tilt, XM540-W270 (joint 2 at z = 0.105 m at home) -->
        <body name="link2" pos="0 0 0.064">
          <inertial pos="3.1e-05 -1.9e-05 0.034172" mass="0.136"
                    fullinertia="1.681e-4 1.345e-4 9.62e-5 4e-7 2.1e-8 -6.2e-8"/>
          <joint name="joint2" type="hinge" axis="0 -1 0" range="-1.5708 1.5708" armature="0.014851" frictionloss="0.2" damping="0"/>
          <geom name="link2_hub" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.02 0.028"/>
          <geom name="link2_hub_vis" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.02 0.028" group="1" contype="0" conaffinity="0" mass="0"/>
          <geom rgba="0.82 0.82 0.84 1" name="link2_bracket" type="box" pos="0 0 0.036" size="0.015 0.028 0.016"/>
          <geom name="link2_bracket_vis" rgba="0.82 0.82 0.84 1" type="box" pos="0 0 0.036" size="0.015 0.028 0.016" group="1" contype="0" conaffinity="0" mass="0"/>

          <!-- axis 3: upper arm twist, XM430-W350 -->
          <body name="link3" pos="0 0 0.065">
            <inertial pos="-0.013722 -0.000081 0.095202" mass="0.321"
                      fullinertia="1.820e-3 1.883e-3 1.586e-4 7.54e-7 -3.730e-5 4.147e-6"/>
            <joint name="joint3" type="hinge" axis="0 0 1" range="-2.7402 2.7402" armature="0.012496" frictionloss="0.2" damping="0"/>
            <geom rgba="0.82 0.82 0.84 1" name="link3_tube" type="capsule" fromto="0 0 0.012 0 0 0.150" size="0.018"/>
            <geom name="link3_tube_vis" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.012 0 0 0.150" size="0.018" group="1" contype="0" conaffinity="0" mass="0"/>
            <geom name="link3_servo" rgba="0.15 0.15 0.16 1" type="box" pos="-0.012 0 0.150" size="0.017 0.023 0.02"/>
            <geom name="link3_servo_vis" rgba="0.15 0.15 0.16 1" type="box" pos="-0.012 0 0.150" size="0.017 0.023 0.02" group="1" contype="0" conaffinity="0" mass="0"/>

            <!-- axis 4: elbow, XM430-W350 (joint 4 at z = 0.355 m; 0.250 m above joint 2) -->
            <body name="link4" pos="0 0 0.185">
              <inertial pos="-0.009388 -6.4e-05 0.08039" mass="0.222"
                        fullinertia="4.889e-4 5.026e-4 1.144e-4 -8.3e-8 -3.905e-6 -2.823e-6"/>
              <joint name="joint4" type="hinge" axis="0 -1 0" range="-2.7751 0" armature="0.012496" frictionloss="0.2" damping="0"/>
              <geom name="link4_hub" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.018 0.025"/>
              <geom name="link4_hub_vis" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.018 0.025" group="1" contype="0" conaffinity="0" mass="0"/>
              <geom rgba="0.82 0.82 0.84 1" name="link4_tube" type="capsule" fromto="0 0 0.02 0 0 0.105" size="0.016"/>
              <geom name="link4_tube_vis" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.02 0 0 0.105" size="0.016" group="1" contype="0" conaffinity="0" mass="0"/>

              <!-- axis 5: lower arm twist, XM430-W350 -->
              <body name="link5" pos="0 0 0.121">
                <inertial pos="-0.000084 0.000462 0.063718" mass="0.207"
                          fullinertia="2.902e-4 2.570e-4 8.751e-5 1.00e-7 -4.77e-7 -1.686e-5"/>
                <joint name="joint5" type="hinge" axis="0 0 1" range="-2.7402 2.7402" armature="0.012496" frictionloss="0.2" damping="0"/>
                <geom rgba="0.82 0.82 0.84 1" name="link5_tube" type="capsule" fromto="0 0 0.010 0 0 0.090" size="0.016"/>
                <geom name="link5_tube_vis" rgba="0.82 0.82 0.84 1" type="capsule" fromto="0 0 0.010 0 0 0.090" size="0.016" group="1" contype="0" conaffinity="0" mass="0"/>
                <geom name="link5_servo" rgba="0.15 0.15 0.16 1" type="box" pos="0 0 0.100" size="0.017 0.023 0.012"/>
                <geom name="link5_servo_vis" rgba="0.15 0.15 0.16 1" type="box" pos="0 0 0.100" size="0.017 0.023 0.012" group="1" contype="0" conaffinity="0" mass="0"/>

                <!-- axis 6: wrist tilt, XM430-W350 (joint 6 at z = 0.605 m; 0.250 m above joint 4) -->
                <body name="link6" pos="0 0 0.129">
                  <inertial pos="0.0061 -0.000826 -0.003549" mass="0.140"
                            fullinertia="4.014e-5 7.349e-5 6.135e-5 -6.39e-7 -2.908e-6 4.9e-7"/>
                  <joint name="joint6" type="hinge" axis="0 -1 0" range="-1.5708 1.5708" armature="0.012496" frictionloss="0.2" damping="0"/>
                  <geom name="link6_hub" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.016 0.02"/>
                  <geom name="link6_hub_vis" rgba="0.15 0.15 0.16 1" type="cylinder" quat="0.7071068 0.7071068 0 0" size="0.016 0.02" group="1" contype="0" conaffinity="0" mass="0"/>

                  <!-- axis 7: wrist rotate, XM430-W350; link 7 is the gripper base (its servo drives axis 8) -->
                  <body name="link7" pos="0 0 0.019">
                    <inertial pos="0.000108 -0.001034 0.020848" mass="0.121"
                              fullinertia="3.204e-5 4.143e-5 4.290e-5 -9.5e-8 2.61e-7 3.88e-7"/>
                    <joint name="joint7" type="hinge" axis="0 0 1" range="-2.9147 2.9147" armature="0.012496" frictionloss="0.2" damping="0"/>
                    <geom name="link7_flange" rgba="0.15 0.15 0.16 1" type="cylinder" pos="0 0 0.004" size="0.016 0.004"/>
                    <geom name="link7_flange_vis" rgba="0.15 0.15 0.16 1" type="cylinder" pos="0 0 0.004" size="0.016 0.004" group="1" contype="0" conaffinity="0" mass="0"/>
                    <!-- gripper mount: finger pivots are (-+0.012, 0, 0.024) from this frame -->
                    <body name="right_hand" pos="0 0 0">
                      <site name="ee" pos="0 0 0" size="0.01 0.01 0.01" rgba="0 0 1 1" type="sphere" group="1"/>
                      <site name="ee_x" pos="0 0 0" size="0.005 .1" quat="0.707105 0.707108 0 0 " rgba="1 0 0 0" type="cylinder" group="1"/>
                      <site name="ee_z" pos="0 0 0" size="0.005 .1" quat="0.707105 0 0 0.707108" rgba="0 0 1 0" type="cylinder" group="1"/>
                      <site name="ee_y" pos="0 0 0" size="0.005 .1" quat="0.707105 0 0.707108 0 " rgba="0 1 0 0" type="cylinder" group="1"/>
                      <camera mode="fixed" name="eye_in_hand" pos="0.04 0 0.02" quat="0 0.707108 0.707108 0" fovy="75"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Direct joint torque (N*m); the limit saturates the command, as the servo does. -->
    <motor name="torq_j1" joint="joint1" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
    <motor name="torq_j2" joint="joint2" ctrlrange="-10.6 10.6" forcerange="-10.6 10.6"/>
    <motor name="torq_j3" joint="joint3" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
    <motor name="torq_j4" joint="joint4" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
    <motor name="torq_j5" joint="joint5" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
    <motor name="torq_j6" joint="joint6" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
    <motor name="torq_j7" joint="joint7" ctrlrange="-4.1 4.1" forcerange="-4.1 4.1"/>
  </actuator>
</mujoco>
