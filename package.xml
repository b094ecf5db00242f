<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>imu_planar_odom</name>
  <version>0.1.0</version>
  <description>
    Planar odometry from a smartphone IMU (Umek and Kos): rest-window bias estimation,
    accelerometer+gyro (Algorithm 1) and accelerometer-only (Algorithm 2) dead reckoning,
    a tracker node publishing nav_msgs/Odometry and nav_msgs/Path, and tools that turn
    phone-app CSV exports into rosbag2 MCAP bags.
  </description>
  <maintainer email="maintainers@imu-planar-odom.invalid">imu_planar_odom maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
