"""Evaluator service: a policy on the fixed test cases through the simulator over the bus."""
