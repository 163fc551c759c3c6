<!-- CupPlacing target of the varied scene: the 12 cm square as a shallow tray, 12 x 12 cm inside,
     with a 3 cm high, 5 mm thick rim that a misplaced cup meets on contact, on a 5 mm floor (a cup
     set down on a lower rim slides in off it: the rim must be high enough to stop it). A 3 cm
     pad under the floor reaches down to the table when the scene lifts the tray (target_height_m);
     below the table it is hidden and, like the table, static (static bodies do not collide).
     Body origin at the centre of the floor's underside. Part names tell the operator which side
     the cup touched (front +x, back -x, left +y, right -y). -->
<mujoco model="tray">
  <asset>
    <material name="tray_mat" rgba="0.15 0.45 0.85 1" specular="0.2" shininess="0.2"/>
    <material name="pad_mat" rgba="0.45 0.45 0.48 1"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="floor" type="box" size="0.065 0.065 0.0025" pos="0 0 0.0025" group="0" material="tray_mat"/>
        <geom name="rim_front" type="box" size="0.0025 0.065 0.015" pos="0.0625 0 0.02" group="0" material="tray_mat"/>
        <geom name="rim_back" type="box" size="0.0025 0.065 0.015" pos="-0.0625 0 0.02" group="0" material="tray_mat"/>
        <geom name="rim_left" type="box" size="0.06 0.0025 0.015" pos="0 0.0625 0.02" group="0" material="tray_mat"/>
        <geom name="rim_right" type="box" size="0.06 0.0025 0.015" pos="0 -0.0625 0.02" group="0" material="tray_mat"/>
        <geom name="pad" type="box" size="0.065 0.065 0.015" pos="0 0 -0.015" group="0" material="pad_mat"/>
      </body>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0" name="bottom_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0.015" name="top_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0.065 0.065 0" name="horizontal_radius_site"/>
    </body>
  </worldbody>
</mujoco>
