"""Trainer service: offline RL (IQL, CQL, TD3+BC) on any reward column of a dataset."""
