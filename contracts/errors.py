"""The root of the project's exceptions: every error SPLC raises on purpose derives from :class:`SplcError`.

It lives with the contracts, the one layer that imports nothing of ours, so that adapters, services and
the contracts' own decoding errors derive from it without a new top-level package. The domain raises
only built-in errors (it may not import the contracts), and its callers turn them into ours where a
user must read them. This module imports nothing, so ``contracts._base`` can import it first.
"""
from __future__ import annotations


class SplcError(Exception):
    """An error whose message is meant for the user: it names what is wrong (a setting, a file, a field).

    Errors that are also a built-in kind stay one (``class ConfigError(SplcError, ValueError)``), so that
    code catching the built-in keeps working; the CLI turns any of them into one line and exit code 2.
    """


__all__ = ["SplcError"]
