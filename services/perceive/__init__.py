"""``splc perceive``: the leg tracker's view of a dataset's transitions, from replayed episodes."""
