cmake_minimum_required(VERSION 3.10)
project(dmp_hfpc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ArmState.msg"
  "msg/HybridCommand.msg"
  "msg/JointEffortCommand.msg"
  "msg/ControllerState.msg"
  "msg/PhaseInfo.msg"
  "msg/ExecutionMetrics.msg"
  "msg/Workspace.msg"
  "srv/ResetScene.srv"
  "srv/StartRecording.srv"
  "srv/StopRecording.srv"
  "srv/SegmentDemonstration.srv"
  "srv/LearnTask.srv"
  "srv/ExecuteTask.srv"
  "srv/ListTasks.srv"
  "srv/SetControlMode.srv"
  "srv/RunDemonstration.srv"
  "action/ExecuteTask.action"
  "action/RunDemonstration.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
