"""The numpy-only parts of reward learning: preference queries and their split, minibatch
streams, reward metrics (AUC), episode windows and reward normalisation. The torch models,
training and relabelling are in ``adapters.learning``."""
