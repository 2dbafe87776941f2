<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crane_adaptive</name>
  <version>0.1.0</version>
  <description>
    Adaptive disturbance-rejection control of a 2D overhead crane with unknown masses:
    Olfati-Saber transforms, a certainty-equivalence law and IV-DREM parameter estimation.
  </description>
  <maintainer email="crane-adaptive@example.com">crane_adaptive maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <depend>std_srvs</depend>
  <!-- the visualizer -->
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rmw_implementation</exec_depend>
  <!-- launch/crane_sim.launch.py only -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- mcap and mcap-ros2-support come from pip (requirements.txt): no rosdep key. -->
  <!-- numba (the structured plant's compiled hot path) comes from pip (requirements.txt,
       pinned with the numpy it is built for): no rosdep key. -->
  <!-- foxglove-sdk (the visualizer's foxglove_port) comes from pip: no rosdep key. -->
  <!-- crane-adaptive evaluate / tune: dask, distributed, optuna (with SQLAlchemy and alembic)
       come from pip (requirements.txt): no rosdep key. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>domain_coordinator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
