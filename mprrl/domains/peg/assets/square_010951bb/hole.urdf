<?xml version="1.0"?>
<robot name="hole_square">
  <link name="block">
    <inertial><mass value="0"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0348388 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0348388 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.5707963" xyz="0.0000000 0.0348388 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.5707963" xyz="0.0000000 0.0348388 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.1415927" xyz="-0.0348388 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.1415927" xyz="-0.0348388 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.7123890" xyz="-0.0000000 -0.0348388 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.7123890" xyz="-0.0000000 -0.0348388 -0.0225000"/><geometry><box size="0.0500000 0.1196777 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1196777 0.1196777 0.0200000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1196777 0.1196777 0.0200000"/></geometry></collision>
  </link>
</robot>
