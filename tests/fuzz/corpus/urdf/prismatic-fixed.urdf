<robot name="p"><link name="a"/><link name="b"/><link name="c"><inertial><mass value="2"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<joint name="f" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0 0 1" rpy="0 1.57 0"/></joint>
<joint name="s" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>
