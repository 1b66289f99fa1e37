"""The ``splc`` command."""
