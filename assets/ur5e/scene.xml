<!--
  evgrasp grasp scene: a table, a black sponge, a transparent acrylic cube, lights and the overhead
  camera mount, and the arm: the complete world (open it in the MuJoCo viewer). World frame = the
  UR5e's controller base frame: ur5e.xml (which mounts the gripper at its flange) is included
  with its `base` at the world origin, the `robot_mount` site on the table top.
  evgrasp.envs.scene.build_scene() applies the scene options (cube, lights, camera mount) to it.

  Geom groups: 0 world, 1 transparent objects (hidden from the depth render, like an active-stereo
  camera that sees through glass), 2 robot visuals, 3 robot collision, 4 sites.
-->
<mujoco model="evgrasp_scene">
  <compiler angle="radian" autolimits="true"/>

  <!-- The arm first: its joints lead qpos, as its home keyframe expects. -->
  <include file="ur5e.xml"/>

  <visual>
    <!-- No headlight: lighting must not depend on which camera renders. -->
    <headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <quality shadowsize="4096"/>
    <map znear="0.01" zfar="20"/>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <default>
    <default class="world">
      <geom contype="1" conaffinity="1" group="0"/>
    </default>
  </default>

  <asset>
    <texture name="floor_grid" type="2d" builtin="checker" rgb1="0.3 0.3 0.32" rgb2="0.25 0.25 0.27"
             width="256" height="256"/>
    <material name="floor" texture="floor_grid" texrepeat="8 8" specular="0" shininess="0"/>
    <material name="table_wood" rgba="0.62 0.55 0.45 1" specular="0.05" shininess="0.05"/>
    <!-- Black sponge: matte, very low reflectance. -->
    <material name="sponge_black" rgba="0.03 0.03 0.03 1" specular="0" shininess="0" reflectance="0"/>
    <!-- Acrylic: clear, strongly specular. -->
    <material name="acrylic" rgba="0.85 0.92 1.0 0.18" specular="1" shininess="1" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0.1 0.4 1.6" dir="-0.06 0.06 -1" directional="false"
           diffuse="0.7 0.7 0.7" specular="0.4 0.4 0.4" ambient="0 0 0" castshadow="true"
           cutoff="60" exponent="1" attenuation="1 0 0"/>
    <light name="fill_light" pos="-0.8 1.2 1.2" dir="0.6 -0.5 -0.6" directional="true"
           diffuse="0.15 0.15 0.15" specular="0 0 0" ambient="0.05 0.05 0.05" castshadow="false"/>

    <geom name="floor" class="world" type="plane" size="3 3 0.05" pos="0 0 -0.75" material="floor"/>
    <body name="table" pos="0 0.35 -0.02">
      <geom name="table_top" class="world" type="box" size="0.6 0.55 0.02" material="table_wood"/>
      <geom name="table_leg" class="world" type="box" size="0.5 0.45 0.355" pos="0 0 -0.375"
            material="table_wood" contype="0" conaffinity="0"/>
    </body>

    <site name="robot_mount" pos="0 0 0" size="0.01" group="4"/>

    <!-- Black sponge, 300 x 200 x 40 mm, a little compliant. -->
    <body name="sponge" pos="0 0.5 0.02">
      <geom name="sponge" class="world" type="box" size="0.15 0.1 0.02" material="sponge_black"
            solref="0.01 1" solimp="0.9 0.95 0.002" friction="1.0 0.01 0.001"/>
      <site name="sponge_top" pos="0 0 0.02" size="0.005" group="4"/>
    </body>

    <!-- 50 mm acrylic cube; density 1190 kg/m^3 gives 148.75 g. -->
    <body name="cube" pos="0 0.5 0.065">
      <freejoint name="cube_joint"/>
      <geom name="cube" type="box" size="0.025 0.025 0.025" density="1190" material="acrylic"
            group="1" condim="4" friction="0.8 0.01 0.001" priority="0"/>
    </body>

    <!-- Fixed overhead mount for the cameras (selected with camera_mount="overhead"). -->
    <body name="overhead_mount" pos="0 0.5 0.45"/>
  </worldbody>
</mujoco>
