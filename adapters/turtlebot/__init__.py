"""TurtleBot 4 adapter: the robot port over ROS 2 on Zenoh (zenoh-bridge-ros2dds or rmw_zenoh).

* :mod:`adapters.turtlebot.ros_keys`: ROS topic keys of both mappings, type hashes, the rmw_zenoh attachment.
* :mod:`adapters.turtlebot.cdr`: CDR (de)serialisation with rosbags and conversions to the port's readings.
* :mod:`adapters.turtlebot.link`: one topic's publisher / subscriber over Zenoh.
* :mod:`adapters.turtlebot.robot`: :class:`TurtleBotRobot`, the :class:`~splc_domain.robot_port.RobotPort`.
"""
from adapters.turtlebot.cdr import CdrError, RosCodec
from adapters.turtlebot.robot import TurtleBotConfig, TurtleBotConfigError, TurtleBotRobot
from adapters.turtlebot.ros_keys import RmwAttachment, RosMapping, RosMappingError

__all__ = ["CdrError", "RosCodec", "RmwAttachment", "RosMapping", "RosMappingError", "TurtleBotConfig",
           "TurtleBotConfigError", "TurtleBotRobot"]
