<!--
  The gripper's defaults, materials, contact exclusions, finger coupling and actuator (a fragment,
  not a model: open gripper.xml or ur5e.xml instead). Included at the top level of gripper.xml and
  ur5e.xml, beside gripper_body.xml (the body tree). MuJoCo parses each kind of section in its own
  order, so this fragment may come after the worldbody that uses its classes.
-->
<mujoco>
  <default>
    <default class="gripper">
      <joint type="slide" range="0 0.0425" armature="0.01" damping="2"/>
      <geom contype="1" conaffinity="1" group="3" rgba="0.2 0.2 0.2 1"/>
      <default class="gripper_visual">
        <geom contype="0" conaffinity="0" group="2" material="gripper_black"/>
      </default>
      <default class="pad">
        <geom type="box" size="0.004 0.011 0.019" condim="4" friction="1.5 0.02 0.002"
              solref="0.004 1" solimp="0.95 0.99 0.001" priority="1" material="pad_gray" group="3"/>
      </default>
      <default class="camera_housing">
        <geom type="box" contype="1" conaffinity="1" group="2" material="gripper_black"/>
      </default>
    </default>
  </default>
  <asset>
    <material name="gripper_black" rgba="0.1 0.1 0.1 1" specular="0.3" shininess="0.3"/>
    <material name="pad_gray" rgba="0.35 0.35 0.35 1" specular="0.1"/>
  </asset>
  <contact>
    <exclude body1="gripper_base" body2="left_finger"/>
    <exclude body1="gripper_base" body2="right_finger"/>
    <exclude body1="left_finger" body2="right_finger"/>
  </contact>
  <equality>
    <joint name="finger_coupling" joint1="right_finger_joint" joint2="left_finger_joint"
           polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>
  <actuator>
    <!-- force = 1500 N/m * (0.0425 m * ctrl / 255 - q) - 20 N s/m * qdot -->
    <general name="gripper" joint="left_finger_joint" ctrlrange="0 255" forcerange="-60 60"
             gainprm="0.25" biasprm="0 -1500 -20" biastype="affine"/>
  </actuator>
</mujoco>
