"""Recorder service: bus traffic into MCAP."""
