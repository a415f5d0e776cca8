"""The one import of PyBullet, without its build banner.

``import pybullet`` prints ``pybullet build time: ...`` from C (to stderr in 3.2.7, to
stdout in other builds), which would corrupt a ``--json`` output or clutter stderr. The
module is imported with file descriptors 1 and 2 pointed at ``os.devnull``; C stdio is
flushed before they are restored. Modules that need PyBullet import it from here.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _flush_all() -> None:
    """Flush Python's and C's stdio buffers, so buffered text goes where it was written to."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def silenced_output(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Point ``fds`` at ``os.devnull`` for the duration; closed descriptors are left alone."""
    _flush_all()
    saved: dict[int, int] = {}
    for fd in fds:
        with contextlib.suppress(OSError):
            saved[fd] = os.dup(fd)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(null, fd)
        yield
    finally:
        _flush_all()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


with silenced_output():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["BulletClient", "pybullet"]
