"""Labeller service: samples segment pairs from a dataset, labels them, publishes each query."""
