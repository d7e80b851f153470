<?xml version="1.0" encoding="utf-8"?>
<!-- dji_m100.urdf: the DJI Matrice 100 quadrotor with a 3-axis camera gimbal, from
     https://github.com/dji-m100-ros/dji_m100_description (commit 088f1f41cdc86675c5a14dda99e9cb24253ed197),
     urdf/dji_m100.urdf.xacro with the files it includes, expanded with the PyPI package xacro 2.2.0
     (`xacro urdf/dji_m100.urdf.xacro`, default arguments) after two edits of the xacro text: every
     `$(find dji_m100_description)` made a local path, and the three gimbal joint macro calls
     `<revolute_gimbal_joint .../>` written `<xacro:revolute_gimbal_joint .../>` (xacro 2 expands only
     prefixed calls; unprefixed, the gimbal links were left unattached). Then the <visual>, <collision>
     and <material> elements and the Gazebo blocks with a `reference` were removed. Every <inertial>
     and <joint> element, and the Gazebo motor-model plugin parameters (the rotor data), are as expanded.
     License: MIT (the package), the rotor macros Apache 2.0 (from RotorS): see NOTICE in this folder. -->
<robot name="dji_m100">
  <link name="base_link">
    </link>
  <joint name="base_joint" type="fixed">
    <origin rpy="0 0 0" xyz="0 0 0" />
    <parent link="base_link" />
    <child link="base_link_inertia" />
  </joint>
  <link name="base_link_inertia">
    <inertial>
      <mass value="2.355" />
      <origin xyz="0 0 0" />
      <inertia ixx="0.1547563" ixy="0.0" ixz="0.0" iyy="0.1658929" iyz="0.0" izz="0.2077" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_multirotor_base_plugin.so" name="multirotor_base_plugin">
      <robotNamespace />
      <linkName>base_link</linkName>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="rotor_0_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0.2404163056034262 -0.2404163056034262 0.1" />
    <axis xyz="0 0 1" />
    <parent link="base_link" />
    <child link="rotor_0" />
  </joint>
  <link name="rotor_0">
    <inertial>
      <mass value="0.08" />
      <inertia ixx="1.559999376e-05" ixy="0.0" ixz="0.0" iyy="0.00253559898576" iyz="0.0" izz="0.0025499989800000004" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="_front_right_motor_model">
      <robotNamespace />
      <jointName>rotor_0_joint</jointName>
      <linkName>rotor_0</linkName>
      <turningDirection>ccw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>1.84858e-05</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>0</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/0</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="rotor_1_joint" type="continuous">
    <origin rpy="0 0 0" xyz="-0.2404163056034262 0.2404163056034262 0.1" />
    <axis xyz="0 0 1" />
    <parent link="base_link" />
    <child link="rotor_1" />
  </joint>
  <link name="rotor_1">
    <inertial>
      <mass value="0.08" />
      <inertia ixx="1.559999376e-05" ixy="0.0" ixz="0.0" iyy="0.00253559898576" iyz="0.0" izz="0.0025499989800000004" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="_back_left_motor_model">
      <robotNamespace />
      <jointName>rotor_1_joint</jointName>
      <linkName>rotor_1</linkName>
      <turningDirection>ccw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>1.84858e-05</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>1</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/1</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="rotor_2_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0.2404163056034262 0.2404163056034262 0.1" />
    <axis xyz="0 0 1" />
    <parent link="base_link" />
    <child link="rotor_2" />
  </joint>
  <link name="rotor_2">
    <inertial>
      <mass value="0.08" />
      <inertia ixx="1.559999376e-05" ixy="0.0" ixz="0.0" iyy="0.00253559898576" iyz="0.0" izz="0.0025499989800000004" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="_front_left_motor_model">
      <robotNamespace />
      <jointName>rotor_2_joint</jointName>
      <linkName>rotor_2</linkName>
      <turningDirection>cw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>1.84858e-05</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>2</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/2</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="rotor_3_joint" type="continuous">
    <origin rpy="0 0 0" xyz="-0.2404163056034262 -0.2404163056034262 0.1" />
    <axis xyz="0 0 1" />
    <parent link="base_link" />
    <child link="rotor_3" />
  </joint>
  <link name="rotor_3">
    <inertial>
      <mass value="0.08" />
      <inertia ixx="1.559999376e-05" ixy="0.0" ixz="0.0" iyy="0.00253559898576" iyz="0.0" izz="0.0025499989800000004" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="_back_right_motor_model">
      <robotNamespace />
      <jointName>rotor_3_joint</jointName>
      <linkName>rotor_3</linkName>
      <turningDirection>cw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>1.84858e-05</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>3</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/3</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <gazebo>
    <plugin filename="libdji_m100_controller_gazebo_hitl.so" name="hitl_controller">
      <allow_contact_sensing>false</allow_contact_sensing>
      <initial_height>1.0</initial_height>
    </plugin>
  </gazebo>
  <gazebo>
    <plugin filename="libgazebo_ros_p3d.so" name="ground_truth_odometry">
      <robotNamespace>/</robotNamespace>
      <bodyName>base_link</bodyName>
      <topicName>ground_truth/odometry</topicName>
      <frameName>/world</frameName>
      <gaussianNoise>0</gaussianNoise>
      <updateRate>20</updateRate>
    </plugin>
  </gazebo>
  <joint name="gimbal_base_joint" type="fixed">
    <parent link="base_link" />
    <child link="gimbal_base_plate" />
  </joint>
  <link name="gimbal_base_plate">
    <inertial>
      <mass value="0.01" />
      <inertia ixx="0.0000125" ixy="0.0" ixz="0.0" iyy="0.0000125" iyz="0.0" izz="0.0000125" />
    </inertial>
  </link>
  <joint name="gimbal_roll_joint" type="revolute">
    <parent link="gimbal_base_plate" />
    <child link="gimbal_roll_link" />
    <axis xyz="1 0 0" />
    <limit effort="0.005" lower="-0.48" upper="0.48" velocity="0.2" />
    <dynamics damping="0.0" friction="0.0" />
    <origin rpy="0 0 0" xyz="0.05 0 -0.04" />
  </joint>
  <transmission name="trans_gimbal_roll_joint">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="gimbal_roll_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="gimbal_roll_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <link name="gimbal_roll_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0" />
      <mass value="0.01" />
      <inertia ixx="0.0000125" ixy="0.0" ixz="0.0" iyy="0.0000125" iyz="0.0" izz="0.0000125" />
    </inertial>
  </link>
  <joint name="gimbal_pitch_joint" type="revolute">
    <parent link="gimbal_roll_link" />
    <child link="gimbal_pitch_link" />
    <axis xyz="0 1 0" />
    <limit effort="0.005" lower="-0.48" upper="0.48" velocity="0.2" />
    <dynamics damping="0.0" friction="0.0" />
    <origin rpy="0 0 0" xyz="0 0 0" />
  </joint>
  <transmission name="trans_gimbal_pitch_joint">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="gimbal_pitch_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="gimbal_pitch_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <link name="gimbal_pitch_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0" />
      <mass value="0.01" />
      <inertia ixx="0.0000125" ixy="0.0" ixz="0.0" iyy="0.0000125" iyz="0.0" izz="0.0000125" />
    </inertial>
  </link>
  <joint name="gimbal_yaw_joint" type="revolute">
    <parent link="gimbal_pitch_link" />
    <child link="gimbal_yaw_link" />
    <axis xyz="0 0 1" />
    <limit effort="0.005" lower="-1.57" upper="1.57" velocity="0.2" />
    <dynamics damping="0.0" friction="0.0" />
    <origin rpy="0 0 0" xyz="0 0 0" />
  </joint>
  <transmission name="trans_gimbal_yaw_joint">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="gimbal_yaw_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="gimbal_yaw_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <link name="gimbal_yaw_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0" />
      <mass value="0.01" />
      <inertia ixx="0.0000125" ixy="0.0" ixz="0.0" iyy="0.0000125" iyz="0.0" izz="0.0000125" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="libgazebo_ros_control.so" name="gazebo_ros_control">
            </plugin>
  </gazebo>
</robot>
