"""TurtleBot 4 emulator: ROS 2 over Zenoh (bridge or rmw_zenoh keys), Create 3 base, RPLIDAR scans of an ORCA crowd."""
