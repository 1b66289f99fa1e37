"""Actuation service: policy actions through the safety governor onto cmd_vel."""
