<!-- Paper box for CaseLoading: 21 cm (local x) x 3 cm (local y) x 8 cm (local z), 60 g, placed standing
     on its 21 x 3 cm face. Body origin at the box's centre. condim 4 adds torsional friction so
     the box pivots less between the finger pads (0.02: rubber-like pads pressing paper over a
     contact patch of about 2 cm; with 0.01 a box met off-centre by a wall tilts in the hand). -->
<mujoco model="paper_box">
  <asset>
    <material name="box_mat" rgba="0.85 0.72 0.50 1" specular="0.1" shininess="0.1"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="paper" type="box" size="0.105 0.015 0.04" mass="0.06" friction="0.8 0.02 0.0001" condim="4" group="0" material="box_mat"/>
      </body>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 -0.04" name="bottom_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0.04" name="top_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0.106 0.015 0" name="horizontal_radius_site"/>
    </body>
  </worldbody>
</mujoco>
