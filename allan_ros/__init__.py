"""allan_ros: live and offline IMU noise analysis with the Allan variance (ROS 2 Jazzy).

The numeric core (``allan``, ``fast``, ``noise_model``, ``segments``, ``streaming``, ``report``,
``synth``, ``io``, ``lsm9ds1``) never imports rclpy; only ``allan_ros.nodes`` does.
"""

__version__ = "0.1.0"
