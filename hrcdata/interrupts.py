"""SIGTERM as a clean stop.

Python's default for SIGTERM kills the process on the spot, so `with` blocks never
unwind and atomic writers leave their temporary files behind. `exit_on_sigterm()`
turns SIGTERM into `SystemExit(143)` instead: every writer's cleanup runs and the
process exits with the status a shell reports for SIGTERM. The CLI installs it for
every verb; worker processes install it for themselves.
"""

from __future__ import annotations

import signal
import threading

# Exit status of a process ended by SIGTERM (128 + 15), as shells report it.
EXIT_SIGTERM = 128 + signal.SIGTERM


def _raise_system_exit(signum, _frame):
    raise SystemExit(128 + signum)


def exit_on_sigterm():
    """Make SIGTERM raise SystemExit(143) in the main thread. Returns the previous
    handler (None when not called from the main thread, where nothing is installed)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_system_exit)
