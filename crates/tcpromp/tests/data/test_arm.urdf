<?xml version="1.0"?>
<robot name="test_arm">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <link name="finger"/><link name="cam_mount"/><link name="cam"/>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" effort="10" velocity="0.1"/></joint>
  <joint name="jt" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/></joint>
  <joint name="jf" type="revolute"><parent link="l3"/><child link="finger"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="1" effort="1" velocity="1"/>
    <mimic joint="j2"/></joint>
  <joint name="jc1" type="fixed"><parent link="base"/><child link="cam_mount"/></joint>
  <joint name="jc2" type="fixed"><parent link="cam_mount"/><child link="cam"/></joint>
</robot>