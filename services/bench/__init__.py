"""Benchmarks that print figures (``splc bench ...``)."""
