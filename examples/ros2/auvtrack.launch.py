"""Launch the auvtrack plant and controller nodes together (``ros2 launch`` needs a ROS 2
installation; the ``ros`` extra of auvtrack does not bring ``launch``).

    ros2 launch auvtrack.launch.py scenario:=physical-ct-current control_period:=0.01

Both nodes run the ``auvtrack`` command line of the Python environment on the PATH.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration


def generate_launch_description():
    scenario = LaunchConfiguration("scenario")
    period = LaunchConfiguration("control_period")
    common = ["--scenario", scenario, "--set", ["settings.control_period=", period]]
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="physical-ct-current"),
        DeclareLaunchArgument("control_period", default_value="0.01",
                              description="the law's sampling period (T)"),
        ExecuteProcess(cmd=["auvtrack", "ros2", "plant", *common], output="screen",
                       name="auvtrack_plant"),
        ExecuteProcess(cmd=["auvtrack", "ros2", "controller", *common], output="screen",
                       name="auvtrack_controller"),
    ])
