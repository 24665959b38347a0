<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>antenna_es</name>
  <version>0.1.0</version>
  <description>
    Extremum-seeking antenna pointing by the symmetric product approximation
    (Wang, Ashrafiuon, Nersesov, MECC 2025) as a ROS 2 software-in-the-loop
    node graph: plant simulator, signal-source emulator, ES controller,
    rosbag2/MCAP recording, replay and analysis.
  </description>
  <maintainer email="dev@antenna-es.invalid">antenna_es developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- launch/*.launch.py (ros2 launch antenna_es ...); not needed by the nodes or antenna-es -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- SGP4 (program track, source motion tle): Debian/Ubuntu python3-sgp4, or pip install sgp4 -->
  <exec_depend>python3-sgp4</exec_depend>
  <!-- foxglove_server: the Foxglove SDK has no system package; pip install foxglove-sdk (.ci/requirements.txt) -->
  <!-- the cernml_es baseline only: no system package; pip install cernml-extremum-seeking==4.2.1 -->
  <!-- Dask (antenna-es study / simulate --grid --scheduler local|ADDRESS): Debian/Ubuntu python3-dask and
       python3-distributed, or pip install dask distributed -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-protobuf</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
