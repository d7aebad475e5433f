<?xml version="1.0"?>
<robot name="hole_circle">
  <link name="block">
    <inertial><mass value="0"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0385000 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0385000 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.1963495" xyz="0.0377602 0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.1963495" xyz="0.0377602 0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.3926991" xyz="0.0355694 0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.3926991" xyz="0.0355694 0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.5890486" xyz="0.0320116 0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.5890486" xyz="0.0320116 0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.7853982" xyz="0.0272236 0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.7853982" xyz="0.0272236 0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.9817477" xyz="0.0213895 0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.9817477" xyz="0.0213895 0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.1780972" xyz="0.0147333 0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.1780972" xyz="0.0147333 0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.3744468" xyz="0.0075110 0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.3744468" xyz="0.0075110 0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.5707963" xyz="0.0000000 0.0385000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.5707963" xyz="0.0000000 0.0385000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.7671459" xyz="-0.0075110 0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.7671459" xyz="-0.0075110 0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 1.9634954" xyz="-0.0147333 0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 1.9634954" xyz="-0.0147333 0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.1598449" xyz="-0.0213895 0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.1598449" xyz="-0.0213895 0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.3561945" xyz="-0.0272236 0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.3561945" xyz="-0.0272236 0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.5525440" xyz="-0.0320116 0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.5525440" xyz="-0.0320116 0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.7488936" xyz="-0.0355694 0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.7488936" xyz="-0.0355694 0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 2.9452431" xyz="-0.0377602 0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 2.9452431" xyz="-0.0377602 0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.1415927" xyz="-0.0385000 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.1415927" xyz="-0.0385000 0.0000000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.3379422" xyz="-0.0377602 -0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.3379422" xyz="-0.0377602 -0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.5342917" xyz="-0.0355694 -0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.5342917" xyz="-0.0355694 -0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.7306413" xyz="-0.0320116 -0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.7306413" xyz="-0.0320116 -0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 3.9269908" xyz="-0.0272236 -0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 3.9269908" xyz="-0.0272236 -0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.1233404" xyz="-0.0213895 -0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.1233404" xyz="-0.0213895 -0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.3196899" xyz="-0.0147333 -0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.3196899" xyz="-0.0147333 -0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.5160394" xyz="-0.0075110 -0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.5160394" xyz="-0.0075110 -0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.7123890" xyz="-0.0000000 -0.0385000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.7123890" xyz="-0.0000000 -0.0385000 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 4.9087385" xyz="0.0075110 -0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 4.9087385" xyz="0.0075110 -0.0377602 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 5.1050881" xyz="0.0147333 -0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 5.1050881" xyz="0.0147333 -0.0355694 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 5.3014376" xyz="0.0213895 -0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 5.3014376" xyz="0.0213895 -0.0320116 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 5.4977871" xyz="0.0272236 -0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 5.4977871" xyz="0.0272236 -0.0272236 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 5.6941367" xyz="0.0320116 -0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 5.6941367" xyz="0.0320116 -0.0213895 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 5.8904862" xyz="0.0355694 -0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 5.8904862" xyz="0.0355694 -0.0147333 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 6.0868358" xyz="0.0377602 -0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 6.0868358" xyz="0.0377602 -0.0075110 -0.0225000"/><geometry><box size="0.0500000 0.0125084 0.0450000"/></geometry></collision>
    <visual><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1270000 0.1270000 0.0200000"/></geometry><material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>
    <collision><origin rpy="0 0 0.0000000" xyz="0.0000000 0.0000000 -0.0550000"/><geometry><box size="0.1270000 0.1270000 0.0200000"/></geometry></collision>
  </link>
</robot>
