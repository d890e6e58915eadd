<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>allan_ros</name>
  <version>0.1.0</version>
  <description>
    Live and offline IMU noise monitoring with the Allan variance: an LSM9DS1 driver with a
    register-level simulated chip, a streaming analyzer node publishing Allan deviation curves
    and fitted IEEE 952 noise terms, and an offline tool for rosbag2 (MCAP, sqlite3), ROS 1 bags
    and CSV that writes Kalibr imu.yaml.
  </description>
  <maintainer email="allan_ros@example.com">allan_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-smbus2</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-allantools-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
