"""Behaviour-policy service: the noisy ORCA robot that commands the simulator for data collection."""
