<!-- Case for CaseLoading, fixed to the table. Inner 22 cm (local x, 1 cm clearance on the box's
     21 cm) x 5 cm (local y, 2 cm clearance on the box's 3 cm: room for the 5 mm placement error
     and the in-hand tilt of a box held across its 3 cm) x 5 cm deep above a 5 mm floor, 1 cm walls.
     The walls are 3 cm lower than the 8 cm box, so fingers holding the box's top 2-3 cm stay above
     the rim. A 3 cm plinth under the floor reaches down to the table when the scene lifts the case
     (target_height_m); below the table it is hidden and static. Body origin at the centre of the
     case's underside (on the table surface). Part names tell the operator which side the box
     touched (front +x, back -x, left +y, right -y). -->
<mujoco model="case">
  <asset>
    <material name="case_mat" rgba="0.35 0.25 0.18 1" specular="0.2" shininess="0.2"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="floor" type="box" size="0.12 0.035 0.0025" pos="0 0 0.0025" group="0" material="case_mat"/>
        <geom name="wall_left" type="box" size="0.12 0.005 0.025" pos="0 0.03 0.03" group="0" material="case_mat"/>
        <geom name="wall_right" type="box" size="0.12 0.005 0.025" pos="0 -0.03 0.03" group="0" material="case_mat"/>
        <geom name="wall_front" type="box" size="0.005 0.025 0.025" pos="0.115 0 0.03" group="0" material="case_mat"/>
        <geom name="wall_back" type="box" size="0.005 0.025 0.025" pos="-0.115 0 0.03" group="0" material="case_mat"/>
        <geom name="plinth" type="box" size="0.12 0.035 0.015" pos="0 0 -0.015" group="0" material="case_mat"/>
      </body>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0" name="bottom_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0.055" name="top_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0.12 0.035 0" name="horizontal_radius_site"/>
    </body>
  </worldbody>
</mujoco>
