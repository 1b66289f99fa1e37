"""Crowd simulator service: lockstep batches of worlds, or one world in real time."""
