"""es_controller alone on a real gimbal (needs a ROS 2 install: launch, launch_ros); docs/gimbal.md.

  ros2 launch antenna_es gimbal.launch.py power_topic:=/beacon/power_dbm
  ros2 launch antenna_es gimbal.launch.py law_file:=my_law.yaml command_topic:=/gimbal_effort/commands
  ros2 service call /es_controller/enable std_srvs/srv/SetBool "{data: true}"

Parameters: config/gimbal_example.yaml (params_file), then law_file if given (``antenna-es tune
--params-out``; the later file wins).  The controller's topics are remapped to the gimbal's with the
*_topic arguments.  It starts disabled (start_enabled: false): zero torque until ~/enable true.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PARAMS_FILE = Path('config') / 'gimbal_example.yaml'
#: es_controller's default topic → the launch argument that remaps it
REMAPS = {
    '/received_power': ('power_topic', 'the beacon receiver power (std_msgs/Float64), power_input plain'),
    '/received_power_stamped': ('power_stamped_topic', 'the power with its measurement stamp '
                                '(geometry_msgs/PointStamped), power_input stamped'),
    '/effort_controller/commands': ('command_topic', 'the effort controller input (std_msgs/Float64MultiArray '
                                    '[tau1, tau2]), e.g. a JointGroupEffortController'),
    '/joint_states': ('joint_states_topic', 'the joint states (sensor_msgs/JointState) for the soft limits'),
}


def _controller(context):
    files = [LaunchConfiguration('params_file').perform(context)]
    law = LaunchConfiguration('law_file').perform(context)
    if law:
        files.append(law)
    remaps = [(topic, LaunchConfiguration(arg).perform(context)) for topic, (arg, _) in REMAPS.items()]
    return [Node(package='antenna_es', executable='es_controller', name='es_controller', parameters=files,
                 remappings=remaps, output='screen')]


def generate_launch_description():
    share = Path(get_package_share_directory('antenna_es'))
    args = [DeclareLaunchArgument('params_file', default_value=str(share / PARAMS_FILE),
                                  description='es_controller parameters (default: config/gimbal_example.yaml)'),
            DeclareLaunchArgument('law_file', default_value='',
                                  description='a second params file, e.g. from antenna-es tune --params-out')]
    args += [DeclareLaunchArgument(arg, default_value=topic, description=text)
             for topic, (arg, text) in REMAPS.items()]
    return LaunchDescription(args + [OpaqueFunction(function=_controller)])
