<?xml ->
<robot name="gar">
  <link name=rti>
& </link>
  <joint name="_rpitd">
002<origin xyz="-þÿÿü%2$877ed"/>
  </joint>
</robot>
