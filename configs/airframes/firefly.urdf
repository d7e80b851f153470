<?xml version="1.0" encoding="utf-8"?>
<!-- firefly.urdf: the AscTec Firefly hexarotor of RotorS, https://github.com/ethz-asl/rotors_simulator
     (commit cd813b7a8c375d677352aa20ad20047feb661126), rotors_description/urdf/firefly.xacro and
     multirotor_base.xacro, expanded with the PyPI package xacro 2.2.0
     (`xacro firefly.xacro namespace:=firefly`, the include `$(find rotors_description)/urdf/` made
     a local path); then the <visual> and <collision> elements and the Gazebo material references
     were removed. Every <inertial> and <joint> element, and the Gazebo motor-model plugin
     parameters (the rotor data), are as expanded.
     Copyright 2015 Fadri Furrer, Michael Burri, Mina Kamel, Janosch Nikolic, Markus Achtelik,
     ASL, ETH Zurich, Switzerland. Licensed under the Apache License, Version 2.0: see NOTICE and
     LICENSE-APACHE-2.0 in this folder. -->
<robot name="firefly">
  <link name="firefly/base_link" />
  <joint name="firefly/base_joint" type="fixed">
    <origin rpy="0 0 0" xyz="0 0 0" />
    <parent link="firefly/base_link" />
    <child link="firefly/base_link_inertia" />
  </joint>
  <link name="firefly/base_link_inertia">
    <inertial>
      <mass value="1.5" />
      <origin xyz="0 0 0" />
      <inertia ixx="0.0347563" ixy="0.0" ixz="0.0" iyy="0.0458929" iyz="0.0" izz="0.0977" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_multirotor_base_plugin.so" name="multirotor_base_plugin">
      <robotNamespace>firefly</robotNamespace>
      <linkName>firefly/base_link</linkName>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_0_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0.18619546181355998 0.1075 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_0" />
  </joint>
  <link name="firefly/rotor_0">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_front_left_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_0_joint</jointName>
      <linkName>firefly/rotor_0</linkName>
      <turningDirection>ccw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>0</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/0</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_1_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0 0.215 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_1" />
  </joint>
  <link name="firefly/rotor_1">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_left_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_1_joint</jointName>
      <linkName>firefly/rotor_1</linkName>
      <turningDirection>cw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>1</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/1</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_2_joint" type="continuous">
    <origin rpy="0 0 0" xyz="-0.18619546181355998 0.1075 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_2" />
  </joint>
  <link name="firefly/rotor_2">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_back_left_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_2_joint</jointName>
      <linkName>firefly/rotor_2</linkName>
      <turningDirection>ccw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>2</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/2</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_3_joint" type="continuous">
    <origin rpy="0 0 0" xyz="-0.18619546181355998 -0.1075 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_3" />
  </joint>
  <link name="firefly/rotor_3">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_back_right_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_3_joint</jointName>
      <linkName>firefly/rotor_3</linkName>
      <turningDirection>cw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>3</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/3</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_4_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0 -0.215 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_4" />
  </joint>
  <link name="firefly/rotor_4">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_right_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_4_joint</jointName>
      <linkName>firefly/rotor_4</linkName>
      <turningDirection>ccw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>4</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/4</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
  <joint name="firefly/rotor_5_joint" type="continuous">
    <origin rpy="0 0 0" xyz="0.18619546181355998 -0.1075 0.037" />
    <axis xyz="0 0 1" />
    <parent link="firefly/base_link" />
    <child link="firefly/rotor_5" />
  </joint>
  <link name="firefly/rotor_5">
    <inertial>
      <mass value="0.005" />
      <inertia ixx="9.7499961e-07" ixy="0.0" ixz="0.0" iyy="4.170414998500001e-05" iyz="0.0" izz="4.2604149625000006e-05" />
    </inertial>
  </link>
  <gazebo>
    <plugin filename="librotors_gazebo_motor_model.so" name="firefly_front_right_motor_model">
      <robotNamespace>firefly</robotNamespace>
      <jointName>firefly/rotor_5_joint</jointName>
      <linkName>firefly/rotor_5</linkName>
      <turningDirection>cw</turningDirection>
      <timeConstantUp>0.0125</timeConstantUp>
      <timeConstantDown>0.025</timeConstantDown>
      <maxRotVelocity>838</maxRotVelocity>
      <motorConstant>8.54858e-06</motorConstant>
      <momentConstant>0.016</momentConstant>
      <commandSubTopic>gazebo/command/motor_speed</commandSubTopic>
      <motorNumber>5</motorNumber>
      <rotorDragCoefficient>8.06428e-05</rotorDragCoefficient>
      <rollingMomentCoefficient>1e-06</rollingMomentCoefficient>
      <motorSpeedPubTopic>motor_speed/5</motorSpeedPubTopic>
      <rotorVelocitySlowdownSim>10</rotorVelocitySlowdownSim>
    </plugin>
  </gazebo>
</robot>
