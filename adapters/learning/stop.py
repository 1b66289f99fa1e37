"""The signal a long training raises when its service is asked to stop (SIGTERM) mid-run."""
from __future__ import annotations

from contracts.errors import SplcError


class TrainingStopped(SplcError, RuntimeError):
    """A training loop's ``should_stop`` said yes before its last step."""
