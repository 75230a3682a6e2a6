<!--
  Universal Robots UR5e arm, written for evgrasp from UR's published data (see README.md here and
  NOTICE at the repository root).

  Frames. Body `base` is UR's controller base frame (the frame of RTDE's actual_TCP_pose). Every
  link body is placed so that its frame is the standard-DH frame i-1 of UR's model, rotated by joint
  i about its local z axis: body pose = T_0 * prod_i [Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)], so the
  `flange` site (UR's tool0) reproduces UR's published forward kinematics exactly.
  Note: ROS's base_link is `base` turned 180 deg about z; evgrasp uses UR's controller frame.

  Dynamics. Link masses and centres of mass are UR's published values (converted into these body
  frames); inertias are solid-cylinder approximations of each link's envelope (UR publishes none).
  Position servos stand in for UR's joint controllers; gravity is compensated (gravcomp) as UR's
  controller does. Velocity limits (180 deg/s) are enforced by evgrasp's controllers, not here.
-->
<mujoco model="ur5e">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002" cone="elliptic" impratio="10"/>

  <default>
    <default class="ur5e">
      <joint axis="0 0 1" range="-6.28319 6.28319" armature="0.1" damping="1" frictionloss="0.1"/>
      <site size="0.005" rgba="1 0.3 0.3 1" group="4"/>
      <default class="size3">
        <position kp="3000" dampratio="1" forcerange="-150 150" ctrlrange="-6.28319 6.28319"/>
        <default class="size3_limited">
          <joint range="-3.14159 3.14159"/>
          <position ctrlrange="-3.14159 3.14159"/>
        </default>
      </default>
      <default class="size1">
        <position kp="800" dampratio="1" forcerange="-28 28" ctrlrange="-6.28319 6.28319"/>
      </default>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" material="ur_blue"/>
      </default>
      <default class="collision">
        <geom type="capsule" group="3" contype="1" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="ur_blue" rgba="0.49 0.68 0.8 1" specular="0.5" shininess="0.3"/>
    <material name="ur_gray" rgba="0.75 0.75 0.75 1" specular="0.5" shininess="0.3"/>
    <material name="ur_black" rgba="0.05 0.05 0.05 1" specular="0.2" shininess="0.2"/>
  </asset>

  <worldbody>
    <body name="base" childclass="ur5e">
      <inertial pos="0 0 0.045" mass="4.0" diaginertia="0.00443 0.00443 0.0072"/>
      <geom name="base_visual" class="visual" type="cylinder" size="0.075 0.045" pos="0 0 0.045"
            material="ur_gray"/>
      <geom name="base_collision" class="collision" type="cylinder" size="0.075 0.045" pos="0 0 0.045"/>

      <body name="shoulder_link" gravcomp="1">
        <!-- UR CoM (0, -0.02561, 0.00193) in DH frame 1 -->
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0102 0.0102 0.0067"/>
        <joint name="shoulder_pan_joint" class="size3"/>
        <geom name="shoulder_visual" class="visual" type="cylinder" size="0.06 0.055" pos="0 0 0.135"/>
        <geom name="shoulder_collision" class="collision" type="cylinder" size="0.06 0.055"
              pos="0 0 0.135"/>

        <body name="upper_arm_link" gravcomp="1" pos="0 0 0.1625" quat="0.70710678 0.70710678 0 0">
          <!-- UR CoM (0.2125, 0, 0.11336) in DH frame 2 -->
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0133 0.1337 0.1337"/>
          <joint name="shoulder_lift_joint" class="size3"/>
          <geom name="shoulder_housing_visual" class="visual" type="cylinder" size="0.06 0.07"
                pos="0 0 0.07"/>
          <geom name="upper_arm_visual" class="visual" size="0.054" fromto="-0.03 0 0.138 -0.395 0 0.138"
                material="ur_gray"/>
          <geom name="upper_arm_collision" class="collision" size="0.058"
                fromto="0 0 0.138 -0.425 0 0.138"/>

          <body name="forearm_link" gravcomp="1" pos="-0.425 0 0">
            <!-- UR CoM (0.15, 0, 0.0265) in DH frame 3 -->
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.0026 0.0405 0.0405"/>
            <joint name="elbow_joint" class="size3_limited"/>
            <geom name="elbow_visual" class="visual" type="cylinder" size="0.05 0.07" pos="0 0 0.075"/>
            <geom name="forearm_visual" class="visual" size="0.039" fromto="-0.03 0 0.015 -0.36 0 0.015"
                  material="ur_gray"/>
            <geom name="forearm_collision" class="collision" size="0.045"
                  fromto="0 0 0.015 -0.3922 0 0.015"/>

            <body name="wrist_1_link" gravcomp="1" pos="-0.3922 0 0">
              <!-- UR CoM (0, -0.0018, 0.01634) in DH frame 4 -->
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.0021 0.0021 0.0013"/>
              <joint name="wrist_1_joint" class="size1"/>
              <geom name="wrist_1_visual" class="visual" type="cylinder" size="0.04 0.065"
                    pos="0 0 0.075"/>
              <geom name="wrist_1_collision" class="collision" size="0.042" fromto="0 0 0.01 0 0 0.135"/>

              <body name="wrist_2_link" gravcomp="1" pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0">
                <!-- UR CoM (0, 0.0018, 0.01634) in DH frame 5 -->
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.0020 0.0020 0.0012"/>
                <joint name="wrist_2_joint" class="size1"/>
                <geom name="wrist_2_visual" class="visual" type="cylinder" size="0.04 0.06"
                      pos="0 0 0.045"/>
                <geom name="wrist_2_collision" class="collision" size="0.042"
                      fromto="0 0 -0.01 0 0 0.10"/>

                <body name="wrist_3_link" gravcomp="1" pos="0 0 0.0997" quat="0.70710678 -0.70710678 0 0">
                  <!-- UR CoM (0, 0, -0.001159) in DH frame 6 -->
                  <inertial pos="0 0 0.0984" mass="0.365" diaginertia="0.00019 0.00019 0.00029"/>
                  <joint name="wrist_3_joint" class="size1"/>
                  <geom name="wrist_3_visual" class="visual" type="cylinder" size="0.04 0.02"
                        pos="0 0 0.078" material="ur_black"/>
                  <geom name="wrist_3_collision" class="collision" type="cylinder" size="0.04 0.02"
                        pos="0 0 0.078"/>
                  <!-- UR tool0: z out of the tool flange. -->
                  <site name="flange" pos="0 0 0.0996"/>
                  <!-- The gripper (and its camera bracket), mounted at the flange: gripper_body.xml. -->
                  <frame name="tool_mount" pos="0 0 0.0996">
                    <include file="gripper_body.xml"/>
                  </frame>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- base is welded to the world, so MuJoCo's parent filter does not apply to it. -->
    <exclude body1="base" body2="shoulder_link"/>
  </contact>

  <actuator>
    <position name="shoulder_pan" class="size3" joint="shoulder_pan_joint"/>
    <position name="shoulder_lift" class="size3" joint="shoulder_lift_joint"/>
    <position name="elbow" class="size3_limited" joint="elbow_joint"/>
    <position name="wrist_1" class="size1" joint="wrist_1_joint"/>
    <position name="wrist_2" class="size1" joint="wrist_2_joint"/>
    <position name="wrist_3" class="size1" joint="wrist_3_joint"/>
  </actuator>

  <!-- The gripper's defaults, materials, contact exclusions, coupling and actuator. -->
  <include file="gripper_defs.xml"/>

  <!-- The one home keyframe: the arm's six joints and servos (MuJoCo fills the rest of a
       larger model, e.g. the scene's cube, from its defaults; the gripper is open). -->
  <keyframe>
    <key name="home" qpos="-1.5707963267948966 -1.5707963267948966 1.5707963267948966
                           -1.5707963267948966 -1.5707963267948966 0"
         ctrl="-1.5707963267948966 -1.5707963267948966 1.5707963267948966
               -1.5707963267948966 -1.5707963267948966 0"/>
  </keyframe>
</mujoco>
