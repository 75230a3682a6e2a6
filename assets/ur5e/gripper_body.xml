<!--
  The gripper's body tree (a fragment, not a model: open gripper.xml or ur5e.xml instead). MuJoCo's
  <include> inserts it where the gripper is mounted: in ur5e.xml's `tool_mount` frame at the
  flange, and in gripper.xml's world. Its defaults, materials, contact exclusions, finger coupling
  and actuator are in gripper_defs.xml, included at the top level of the same two models.
  Frame of `gripper_base`: z out of the tool, the fingers close along x; `tcp` lies between the
  pads.
-->
<mujoco>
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
</mujoco>
