<!--
  The MKZ on a long straight two-lane road (3.6 m lanes, ego lane centred on y = 0), for viewing
  and quick physics checks: `python -m mujoco.viewer --mjcf=scene_straight.xml`.
  The twin composes its run scenes from the same parts in Python (twin/scene/compose.py).
-->
<mujoco model="mkz_scene_straight">
  <include file="mkz.xml"/>

  <option timestep="0.002" integrator="Euler"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35"/>
    <map znear="0.05" zfar="600"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1" width="256" height="256"/>
    <texture name="grass" type="2d" builtin="checker" rgb1="0.26 0.36 0.17" rgb2="0.30 0.40 0.20" width="256"
             height="256" mark="random" random="0.2" markrgb="0.35 0.33 0.2"/>
    <material name="grass" texture="grass" texrepeat="400 400"/>
    <material name="asphalt" rgba="0.22 0.22 0.23 1" specular="0.1"/>
    <material name="paint_white" rgba="0.93 0.93 0.90 1" specular="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 50" dir="0.3 0.2 -1" diffuse="0.8 0.8 0.78" castshadow="false"/>
    <geom name="ground" type="plane" size="0 0 1" material="grass" contype="1" conaffinity="1"/>
    <body name="road">
      <!-- 1 km of road from x = -50 m; lines 0.15 m wide -->
      <geom name="surface" type="box" pos="450 1.8 0.001" size="500 3.9 0.001" material="asphalt" contype="0" conaffinity="0" group="1"/>
      <geom name="edge_line_right" type="box" pos="450 -1.725 0.0025" size="500 0.075 0.0005" material="paint_white" contype="0" conaffinity="0" group="1"/>
      <geom name="edge_line_left" type="box" pos="450 5.325 0.0025" size="500 0.075 0.0005" material="paint_white" contype="0" conaffinity="0" group="1"/>
      <!-- the dashed centre line is drawn as one solid stripe here; the twin's composed scenes dash it -->
      <geom name="centre_line" type="box" pos="450 1.8 0.0025" size="500 0.075 0.0005" material="paint_white" contype="0" conaffinity="0" group="1" rgba="0.93 0.80 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
