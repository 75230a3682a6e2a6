<!--
  Parallel-jaw gripper sized like a Robotiq 2F-85 (85 mm stroke, about 0.9 kg), plus the wrist
  bracket that carries evgrasp's eye-in-hand cameras. Written for evgrasp; numbers from Robotiq's
  public 2F-85 specification (stroke 85 mm, grip force 20-235 N, mass 0.9 kg) and Prophesee /
  Intel public data for the cameras (see README.md here).

  Frame of `gripper_base`: mounted at the arm's `flange` site; z points out of the tool, the
  fingers close along x. `tcp` is the point between the finger pads.

  Actuator `gripper` takes the real gripper's command 0..255 (0 open, 255 closed), mapped linearly
  to the finger travel 0..42.5 mm per finger; the second finger follows through a joint equality.
-->
<mujoco model="gripper_2f85_like">
  <compiler angle="radian" autolimits="true"/>
  <!-- The same options as ur5e.xml, which mounts this gripper at its flange. -->
  <option integrator="implicitfast" timestep="0.002" cone="elliptic" impratio="10"/>

  <!-- The parts of the gripper, shared with ur5e.xml (which mounts it at its flange). -->
  <include file="gripper_defs.xml"/>

  <worldbody>
    <include file="gripper_body.xml"/>
  </worldbody>
</mujoco>
