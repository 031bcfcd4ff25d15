<?xml version="1.0"?>
<!--
  torchprox's robot: a Pepper-sized holonomic robot for social navigation (kinematics and
  collision boxes only, no meshes). Units: metres, radians.

  Frames follow Pepper's URDF (ros-naoqi pepper_robot / pepper_description) so that the same code
  reads both: the root `base_footprint` lies on the floor, x forward, z up; `torso`; the joints
  `HeadYaw` (torso -> Neck, about z) and `HeadPitch` (Neck -> Head, about y, positive looks down)
  with Pepper's origins and limits; the head frame `Head` is where both head axes cross.

  The holonomic base (x, y, yaw) is not a joint here, as in Pepper's URDF: the base pose is
  applied as a transform world -> base_footprint (torchprox.robot.RobotModel), so the chain's only
  degrees of freedom are the two actuated head joints.

  Dimensions. Pepper's published size (SoftBank): 1.21 m tall, 0.48 m wide, 0.425 m deep. The
  collision geometry spans exactly that: the base box is 0.425 (x) by 0.48 (y), centred under
  base_footprint, and the top of the head sphere is at 1.21 m. Offsets from pepper.urdf:
    torso 0.820 m above the floor at zero leg angles: HipRoll 0.139 + HipPitch 0.079
      + KneePitch 0.268 + base_footprint 0.334 (Pepper's x offset of 2e-05 m is dropped);
    HeadYaw origin torso + (-0.038, 0, 0.1699), so the head frame is at (-0.038, 0, 0.9899);
    HeadPitch origin at the HeadYaw origin (no offset), as in Pepper;
    head sphere centre Head + (0, 0, 0.1101), i.e. 1.100 m above the floor (Pepper's head centre
      of mass: Head + (0.00312, 0, 0.11152), 1.101 m), radius 0.11, top 1.210 m (Pepper's
      HeadTouchMiddle sensor: Head + (0.0041, 0, 0.2159), 1.206 m);
    CameraTop_frame Head + (0.08601, 0, 0.16284), Pepper's forehead camera (1.153 m).
  The leg and torso shapes are rough stand-ins (inside the base's extent); planners use the
  base footprint.
-->
<robot name="torchprox_pepper">
  <material name="white">
    <color rgba="0.92 0.92 0.92 1"/>
  </material>
  <material name="grey">
    <color rgba="0.55 0.55 0.6 1"/>
  </material>

  <!-- Floor frame under the base's centre. Collisions: the base box, then the leg. -->
  <link name="base_footprint">
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry>
        <box size="0.425 0.48 0.30"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.49" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.12" length="0.38"/>
      </geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry>
        <box size="0.425 0.48 0.30"/>
      </geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.49" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.12" length="0.38"/>
      </geometry>
    </collision>
  </link>

  <joint name="torso_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="torso"/>
    <origin xyz="0 0 0.82" rpy="0 0 0"/>
  </joint>

  <!-- Torso from 0.68 m to 0.96 m above the floor. -->
  <link name="torso">
    <visual>
      <origin xyz="-0.01 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.22 0.30 0.28"/>
      </geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="-0.01 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.22 0.30 0.28"/>
      </geometry>
    </collision>
  </link>

  <joint name="HeadYaw" type="revolute">
    <parent link="torso"/>
    <child link="Neck"/>
    <origin xyz="-0.038 0 0.1699" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.08567" upper="2.08567" effort="5.428" velocity="7.33998"/>
  </joint>

  <link name="Neck"/>

  <joint name="HeadPitch" type="revolute">
    <parent link="Neck"/>
    <child link="Head"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.706858" upper="0.637045" effort="2.666" velocity="9.22756"/>
  </joint>

  <link name="Head">
    <visual>
      <origin xyz="0 0 0.1101" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.11"/>
      </geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1101" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.11"/>
      </geometry>
    </collision>
  </link>

  <joint name="CameraTop_sensor_fixedjoint" type="fixed">
    <parent link="Head"/>
    <child link="CameraTop_frame"/>
    <origin xyz="0.08601 0 0.16284" rpy="0 0 0"/>
  </joint>

  <link name="CameraTop_frame"/>
</robot>
