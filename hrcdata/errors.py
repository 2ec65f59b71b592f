"""User-facing errors.

Anything a user can cause (bad arguments, bad or foreign files) raises `HrcdataError`
with a one-line message that says what is wrong, where, and what to do. The CLI prints
that line and exits non-zero; it never shows a traceback for these.
"""

from __future__ import annotations


class HrcdataError(Exception):
    """A user mistake or bad input, reported as one line."""

    exit_code = 2

    def __init__(self, message: str):
        # Keep it one line whatever the caller passed.
        super().__init__(" ".join(str(message).split()))


class BadInputError(HrcdataError):
    """A file or argument that cannot be used (truncated, foreign, missing topics...)."""


# Exit code of a batch that finished but lost some of its inputs or outputs (a bad
# file, a failed episode); 2 is a usage or input error that stopped the whole run.
EXIT_PARTIAL_FAILURE = 1


class Interrupted(HrcdataError):
    """A run stopped by Ctrl-C or SIGTERM after keeping what it finished; the message
    says what was kept, `exit_code` is 130 (SIGINT) or 143 (SIGTERM)."""

    def __init__(self, exit_code: int, message: str):
        super().__init__(message)
        self.exit_code = exit_code
