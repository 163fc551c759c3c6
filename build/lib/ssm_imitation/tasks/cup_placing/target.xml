<!-- CupPlacing target: the 12 cm square the cup must end in, a 1 mm visual-only plate on the table
     (no collision: contype/conaffinity 0, group 1), so it adds no edge the cup could catch on.
     Body origin at the square's centre on the table surface. -->
<mujoco model="target">
  <asset>
    <material name="target_mat" rgba="0.15 0.45 0.85 0.6"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="square" type="box" size="0.06 0.06 0.0005" pos="0 0 0.0005" contype="0" conaffinity="0" group="1" material="target_mat"/>
      </body>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0" name="bottom_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0.001" name="top_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0.06 0.06 0" name="horizontal_radius_site"/>
    </body>
  </worldbody>
</mujoco>
