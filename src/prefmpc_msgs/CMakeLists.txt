cmake_minimum_required(VERSION 3.8)
project(prefmpc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PlantState.msg"
  "msg/Episode.msg"
  "msg/Control.msg"
  "msg/ObjectiveParams.msg"
  "msg/Trajectory.msg"
  "msg/PendingQuery.msg"
  "msg/PendingSet.msg"
  "msg/LearnerStatus.msg"
  "msg/LearnerProgress.msg"
  "msg/LabellerDescription.msg"
  "srv/Compare.srv"
  "srv/Answer.srv"
  "srv/ResetEpisode.srv"
  "srv/Withdraw.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
