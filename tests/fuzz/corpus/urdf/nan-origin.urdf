<robot name="n"><link name="a"/><link name="b"/><joint name="j" type="continuous"><parent link="a"/><child link="b"/><origin xyz="nan 0 0"/><axis xyz="0 1 0"/></joint></robot>
