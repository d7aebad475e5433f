<?xml version="1.0"?>
<robot name="hole_triangle">
  <link name="block">
    <inertial><mass value="0"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0322500 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0322500 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.0943951" xyz="-0.0161250 0.0279293 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.0943951" xyz="-0.0161250 0.0279293 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.1887902" xyz="-0.0161250 -0.0279293 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.1887902" xyz="-0.0161250 -0.0279293 -0.0225000"/><geometry><box size="0.0500000 0.1983198 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1145000 0.1145000 0.0200000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1145000 0.1145000 0.0200000"/></geometry></collision>
  </link>
</robot>
