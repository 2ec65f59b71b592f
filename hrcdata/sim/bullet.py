"""PyBullet, imported and connected without its native banners.

PyBullet's C core prints "pybullet build time: ..." at import and "argv[0]=" at
connect straight to file descriptors 2 and 1, past `sys.stdout`, so they would land in
the middle of a CLI's output (and in anything piped from it). We silence the two
descriptors for just those calls.
"""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def native_output_silenced():
    """Send fds 1 and 2 to /dev/null inside the block (Python-level streams flushed first)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


with native_output_silenced():
    import pybullet  # noqa: E402  (the banner is printed on first import)
    from pybullet_utils import bullet_client  # noqa: E402


def connect_direct() -> "bullet_client.BulletClient":
    """A new headless (DIRECT) PyBullet client of its own."""
    with native_output_silenced():
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
