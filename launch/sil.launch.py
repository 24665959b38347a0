"""The SIL graph of ``antenna-es run`` under ros2 launch (needs a ROS 2 install: launch, launch_ros).

  ros2 launch antenna_es sil.launch.py                          # paper scenario, its posture, 60 s, lockstep
  ros2 launch antenna_es sil.launch.py scenario:=depoint duration:=30 out:=bags/depoint1
  ros2 launch antenna_es sil.launch.py scenario:=ku_receiver mode:=realtime record:=false

plant_simulator, signal_source, es_controller, and with a bag bag_recorder and scene_markers, each with
the parameters ``antenna-es run`` computes for the scenario (antenna_es.sil.launchfile writes the params
files, named in the log).
The launch ends when the plant has simulated ``duration`` s.  Unlike ``antenna-es run`` it pins no CPUs
and prints no summary: ``antenna-es analyze BAG`` does that.  Without a ROS install: ``antenna-es run``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: launch argument: (default, description); '' = the scenario's own sil: value
ARGUMENTS = {
    'scenario': ('paper', 'scenario name (config/scenarios/NAME.yaml) or a scenario YAML file'),
    'posture': ('', "initial posture, one of the scenario's postures (default: its sil.posture)"),
    'duration': ('', "simulated seconds (default: the scenario's sil.duration)"),
    'mode': ('', "lockstep or realtime (default: the scenario's sil.mode)"),
    'record': ('true', 'true: record the run with bag_recorder; false: no bag'),
    'out': ('', 'bag directory to create, must not exist (default: bags/<scenario>_<posture>_<time>)'),
}


def _graph(context):
    from antenna_es.sil.launchfile import sil_params_files
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    if arg['record'].lower() not in ('true', 'false'):
        raise ValueError(f"record:={arg['record']!r} is not allowed; allowed: true, false")
    files = sil_params_files(scenario=arg['scenario'], posture=arg['posture'], duration=arg['duration'],
                             mode=arg['mode'], record=arg['record'].lower() == 'true', out=arg['out'])
    nodes = {name: Node(package='antenna_es', executable=name, name=name, parameters=[str(path)], output='screen')
             for name, path in files.items()}
    finished = OnProcessExit(target_action=nodes['plant_simulator'],
                             on_exit=[EmitEvent(event=Shutdown(reason='plant_simulator finished'))])
    return [LogInfo(msg=f'antenna_es SIL graph, params files: {", ".join(map(str, files.values()))}'),
            *nodes.values(), RegisterEventHandler(finished)]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()] + [OpaqueFunction(function=_graph)])
