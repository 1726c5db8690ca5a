"""ros2 launch underact_bringup sim.launch.py [clock_mode:=realtime] [duration:=30.0]

The same graph as `ros2 run underact_bringup bringup`, for hosts with ros2 launch: plant,
both controllers, supervisor and reference, with the workspace's config/ files.  The
initial state and gains come from config/graph.yaml (edit it or pass another file as
graph_file:=...).  Discovery stays on this host unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable, Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    config = PathJoinSubstitution([FindPackageShare("underact_bringup"), "config"])
    graph_file = LaunchConfiguration("graph_file")
    plant_arm = LaunchConfiguration("plant_arm")
    controller_arm = LaunchConfiguration("controller_arm")
    common = {"control_rate": LaunchConfiguration("control_rate")}
    return LaunchDescription([
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               EnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", default_value="LOCALHOST")),
        DeclareLaunchArgument("graph_file", default_value=PathJoinSubstitution([config, "graph.yaml"])),
        DeclareLaunchArgument("plant_arm", default_value=PathJoinSubstitution([config, "arm_simulation.yaml"])),
        DeclareLaunchArgument("controller_arm", default_value=PathJoinSubstitution([config, "arm_simulation.yaml"])),
        DeclareLaunchArgument("clock_mode", default_value="lockstep"),
        DeclareLaunchArgument("duration", default_value="30.0"),
        DeclareLaunchArgument("control_rate", default_value="100.0"),
        Node(package="underact_sim", executable="plant_simulator", name="plant_simulator", output="screen",
             parameters=[graph_file, plant_arm, common, {"clock_mode": LaunchConfiguration("clock_mode"),
                                                         "duration": LaunchConfiguration("duration")}],
             on_exit=Shutdown()),
        Node(package="underact_control", executable="collocated_controller", name="controller1", output="screen",
             parameters=[graph_file, controller_arm, common]),
        Node(package="underact_control", executable="noncollocated_controller", name="controller2", output="screen",
             parameters=[graph_file, controller_arm, common]),
        Node(package="underact_control", executable="supervisor", name="supervisor", output="screen",
             parameters=[graph_file]),
        Node(package="underact_control", executable="reference", name="reference", output="screen",
             parameters=[graph_file]),
    ])
