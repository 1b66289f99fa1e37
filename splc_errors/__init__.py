"""The root of the project's exceptions: every error SPLC raises on purpose derives from :class:`SplcError`.

It is a package of its own that imports nothing, because every layer must reach it and the layering
rules (tests/unit/test_architecture.py) leave no existing package that all may import: the contracts
import nothing of ours, and the domain imports neither the contracts nor the adapters or services.
"""
from __future__ import annotations


class SplcError(Exception):
    """An error whose message is meant for the user: it names what is wrong (a setting, a file, a field).

    Errors that are also a built-in kind stay one (``class ConfigError(SplcError, ValueError)``), so that
    code catching the built-in keeps working; the CLI turns any of them into one line and exit code 2.
    """


__all__ = ["SplcError"]
