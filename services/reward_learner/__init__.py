"""Reward learner service: a Preference Transformer (or MLP) reward from a preference dataset."""
