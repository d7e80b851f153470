<?xml version="1.0"?>
<!-- The paper's vehicle of configs/paper.toml [model] written as a URDF: an X quadrotor
     body (4.5 kg, principal inertia 0.075/0.075/0.12 kg m^2, centre of mass at the body
     origin) and two uniform thin rods (0.2 m, 0.3 kg; 0.3 m, 0.45 kg) on joints about the
     body y axis, joint 1 at r0 = (0, 0, -0.1) m.  A rod of mass m and length L hanging
     along -z has its centre at -L/2 and inertia m L^2 / 12 about x and y, none about z.
     The payload is held at the frame "gripper" at the tip of rod 2.
     tests/test_airframe_urdf.py checks M, N, G and B against the generated model. -->
<robot name="paper">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.075" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.12"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.003375" ixy="0" ixz="0" iyy="0.003375" iyz="0" izz="0"/>
    </inertial>
  </link>
  <link name="gripper"/>
  <joint name="eps1" type="revolute">
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
    <parent link="body"/>
    <child link="link1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="100"/>
  </joint>
  <joint name="eps2" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="100"/>
  </joint>
  <joint name="grip" type="fixed">
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="gripper"/>
  </joint>
</robot>
