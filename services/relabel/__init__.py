"""Relabel service: reward columns (learned or handcrafted) for every transition of a dataset."""
