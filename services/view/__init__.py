"""``splc view``: the running system in Foxglove, over its WebSocket protocol (issue 17)."""
