<!-- Empty cup for CupPlacing: 7 cm outer diameter (across the flats), 9 cm high, 3 mm walls,
     50 g (42 g walls, 8 g bottom). Walls: 16 boxes of 3 mm x 13.6 mm x 8.9 cm on the 33.5 mm circle
     (2 % tangential overlap closes the corners); bottom: a 3 mm plate, a square inscribed in the
     wall circle. The walls stop 1 mm above the cup's underside, so an upright cup stands on the
     plate alone (a few contacts instead of 4 per wall segment: the step cost stays low); tilted
     by more than ~2 deg it rests on the wall rim, as a real cup. Body origin at the cup's centre,
     4.5 cm above its underside. Collision geoms are group 0 (robosuite adds visual copies);
     condim 4 adds torsional friction so the cup does not spin between the finger pads. -->
<mujoco model="cup">
  <asset>
    <material name="cup_mat" rgba="0.93 0.93 0.88 1" specular="0.3" shininess="0.2"/>
  </asset>
  <worldbody>
    <body>
      <body name="object">
        <geom name="wall00" type="box" size="0.0015 0.00680 0.0445" pos="0.03350 0.00000 0.0005" euler="0 0 0.00000" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall01" type="box" size="0.0015 0.00680 0.0445" pos="0.03095 0.01282 0.0005" euler="0 0 0.39270" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall02" type="box" size="0.0015 0.00680 0.0445" pos="0.02369 0.02369 0.0005" euler="0 0 0.78540" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall03" type="box" size="0.0015 0.00680 0.0445" pos="0.01282 0.03095 0.0005" euler="0 0 1.17810" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall04" type="box" size="0.0015 0.00680 0.0445" pos="0.00000 0.03350 0.0005" euler="0 0 1.57080" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall05" type="box" size="0.0015 0.00680 0.0445" pos="-0.01282 0.03095 0.0005" euler="0 0 1.96350" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall06" type="box" size="0.0015 0.00680 0.0445" pos="-0.02369 0.02369 0.0005" euler="0 0 2.35619" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall07" type="box" size="0.0015 0.00680 0.0445" pos="-0.03095 0.01282 0.0005" euler="0 0 2.74889" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall08" type="box" size="0.0015 0.00680 0.0445" pos="-0.03350 0.00000 0.0005" euler="0 0 3.14159" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall09" type="box" size="0.0015 0.00680 0.0445" pos="-0.03095 -0.01282 0.0005" euler="0 0 3.53429" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall10" type="box" size="0.0015 0.00680 0.0445" pos="-0.02369 -0.02369 0.0005" euler="0 0 3.92699" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall11" type="box" size="0.0015 0.00680 0.0445" pos="-0.01282 -0.03095 0.0005" euler="0 0 4.31969" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall12" type="box" size="0.0015 0.00680 0.0445" pos="-0.00000 -0.03350 0.0005" euler="0 0 4.71239" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall13" type="box" size="0.0015 0.00680 0.0445" pos="0.01282 -0.03095 0.0005" euler="0 0 5.10509" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall14" type="box" size="0.0015 0.00680 0.0445" pos="0.02369 -0.02369 0.0005" euler="0 0 5.49779" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="wall15" type="box" size="0.0015 0.00680 0.0445" pos="0.03095 -0.01282 0.0005" euler="0 0 5.89049" mass="0.002625" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
        <geom name="bottom" type="box" size="0.0237 0.0237 0.0015" pos="0 0 -0.0435" mass="0.008" friction="1.0 0.01 0.0001" condim="4" group="0" material="cup_mat"/>
      </body>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 -0.0450" name="bottom_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0 0 0.0450" name="top_site"/>
      <site rgba="0 0 0 0" size="0.005" pos="0.0350 0.0350 0" name="horizontal_radius_site"/>
    </body>
  </worldbody>
</mujoco>
