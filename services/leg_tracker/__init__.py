"""Leg tracker service: LiDAR scans plus odometry in, tracked pedestrians out."""
