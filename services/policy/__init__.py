"""Policy service: a navigation policy on live odometry, goal and pedestrians, publishing PolicyAction."""
