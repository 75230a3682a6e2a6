<!--
  Parallel-jaw gripper sized like a Robotiq 2F-85 (85 mm stroke, about 0.9 kg), plus the wrist
  bracket that carries evgrasp's eye-in-hand cameras. Written for evgrasp; numbers from Robotiq's
  public 2F-85 specification (stroke 85 mm, grip force 20-235 N, mass 0.9 kg) and Prophesee /
  Intel public data for the cameras (see README.md here).

  Frame of `gripper_base`: attached at the arm's `flange` site; z points out of the tool, the
  fingers close along x. `tcp` is the point between the finger pads.

  Actuator `gripper` takes the real gripper's command 0..255 (0 open, 255 closed), mapped linearly
  to the finger travel 0..42.5 mm per finger; the second finger follows through a joint equality.
-->
<mujoco model="gripper_2f85_like">
  <compiler angle="radian" autolimits="true"/>
  <!-- The same options as ur5e.xml, which attaches this model at its flange. -->
  <option integrator="implicitfast" timestep="0.002" cone="elliptic" impratio="10"/>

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

  <worldbody>
    <body name="gripper_base" childclass="gripper" gravcomp="1">
      <inertial pos="0 0 0.06" mass="0.9" diaginertia="0.0015 0.0012 0.0009"/>
      <geom name="coupling" type="cylinder" size="0.0375 0.0075" pos="0 0 0.0075"/>
      <geom name="housing" type="box" size="0.045 0.032 0.04" pos="0 0 0.055"/>
      <geom name="palm" type="box" size="0.065 0.02 0.01" pos="0 0 0.105"/>

      <!-- Wrist bracket: event camera on -y, depth camera on +y, both tilted 15 deg toward the tool
           axis. MuJoCo cameras look down their -z axis (OpenCV: +z); see evgrasp.envs.cameras.
           gravcomp: the whole tool is the payload UR's controller compensates; without it the
           bracket's 0.24 kg sags the arm by ~0.4 mrad, and the slow creep that follows makes a
           "still" arm move by tens of urad. -->
      <body name="camera_bracket" gravcomp="1">
        <geom name="bracket_plate" class="camera_housing" size="0.02 0.11 0.004" pos="0 0 0.03"/>
        <geom name="event_camera_housing" class="camera_housing" size="0.022 0.022 0.03"
              pos="0 -0.095 0.045"/>
        <geom name="depth_camera_housing" class="camera_housing" size="0.045 0.0125 0.0125"
              pos="0 0.095 0.045"/>
        <camera name="event_camera" pos="0 -0.095 0.078" xyaxes="1 0 0 0 -0.96593 0.25882"
                resolution="640 480" sensorsize="0.0096 0.0072" focalpixel="552 568"
                principalpixel="8.5 -11.5"/>
        <camera name="depth_camera" pos="0 0.095 0.06" xyaxes="1 0 0 0 -0.96593 -0.25882"
                resolution="848 480" sensorsize="0.002544 0.00144" focalpixel="447 433"
                principalpixel="0 0"/>
      </body>

      <body name="left_finger" pos="0 0 0.11" gravcomp="1">
        <inertial pos="0.05 0 0.03" mass="0.05" diaginertia="2e-5 2e-5 1e-5"/>
        <joint name="left_finger_joint" axis="-1 0 0"/>
        <geom name="left_finger_link" class="gripper_visual" type="box" size="0.006 0.012 0.03"
              pos="0.0525 0 0.02"/>
        <geom name="left_pad" class="pad" pos="0.0465 0 0.038"/>
      </body>
      <body name="right_finger" pos="0 0 0.11" gravcomp="1">
        <inertial pos="-0.05 0 0.03" mass="0.05" diaginertia="2e-5 2e-5 1e-5"/>
        <joint name="right_finger_joint" axis="1 0 0"/>
        <geom name="right_finger_link" class="gripper_visual" type="box" size="0.006 0.012 0.03"
              pos="-0.0525 0 0.02"/>
        <geom name="right_pad" class="pad" pos="-0.0465 0 0.038"/>
      </body>
      <site name="tcp" pos="0 0 0.148" size="0.004" rgba="1 0 0 1" group="4"/>
    </body>
  </worldbody>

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
