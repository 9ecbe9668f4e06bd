<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14 R820 as built into flexgrasp (crates/flexgrasp-core/src/robot/iiwa14.rs and
     robot/geometry.rs): the same link and joint names, joint origins, limits (rad, rad/s) and
     link shapes. Visual shapes are the envelope cylinders of each link; collision shapes are the
     same cylinders 8 mm wider and 5 mm longer at each end. Plain URDF (no xacro, no meshes).
     The tests load this file and compare it with the built-in model. -->
<robot name="iiwa14">
  <material name="grey">
    <color rgba="0.6 0.6 0.6 1"/>
  </material>
  <material name="orange">
    <color rgba="1 0.4235 0.0392 1"/>
  </material>
  <link name="link0">
    <visual>
      <origin xyz="-0.015 0 0.07" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.139" length="0.17"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.015 0 0.07" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.147" length="0.18"/>
      </geometry>
    </collision>
  </link>
  <link name="link1">
    <visual>
      <origin xyz="0 -0.014 0.14" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.101" length="0.29"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.014 0.14" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.109" length="0.3"/>
      </geometry>
    </collision>
  </link>
  <link name="link2">
    <visual>
      <origin xyz="0 0.056 0.035" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.101" length="0.29"/>
      </geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.056 0.035" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.109" length="0.3"/>
      </geometry>
    </collision>
  </link>
  <link name="link3">
    <visual>
      <origin xyz="0 0.025 0.137" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.092" length="0.29"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.025 0.137" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.3"/>
      </geometry>
    </collision>
  </link>
  <link name="link4">
    <visual>
      <origin xyz="0 0.056 0.025" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.092" length="0.25"/>
      </geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.056 0.025" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.26"/>
      </geometry>
    </collision>
  </link>
  <link name="link5">
    <visual>
      <origin xyz="0 0.03 0.13" rpy="-0.3 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.29"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.03 0.13" rpy="-0.3 0 0"/>
      <geometry>
        <cylinder radius="0.078" length="0.3"/>
      </geometry>
    </collision>
  </link>
  <link name="link6">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.13"/>
      </geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0.035 0" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.065" length="0.07"/>
      </geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.078" length="0.14"/>
      </geometry>
    </collision>
    <collision>
      <origin xyz="0 0.035 0" rpy="1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.073" length="0.08"/>
      </geometry>
    </collision>
  </link>
  <link name="link7">
    <visual>
      <origin xyz="0 0 0.017" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.052" length="0.056"/>
      </geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.017" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.066"/>
      </geometry>
    </collision>
  </link>
  <link name="flange"/>
  <joint name="joint1" type="revolute">
    <parent link="link0"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- ±170°, 85°/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="320" velocity="1.4835298641951802"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <!-- ±120°, 85°/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="320" velocity="1.4835298641951802"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <!-- ±170°, 100°/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="176" velocity="1.7453292519943295"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- ±120°, 75°/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="176" velocity="1.3089969389957472"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <!-- ±170°, 130°/s -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="110" velocity="2.2689280275926285"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- ±120°, 135°/s -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="40" velocity="2.356194490192345"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <!-- ±175°, 135°/s -->
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" effort="40" velocity="2.356194490192345"/>
  </joint>
  <joint name="joint_flange" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
</robot>
