"""Foxglove: the project's messages in Foxglove's schemas, for its live server and its MCAP files (the foxglove-sdk package)."""
