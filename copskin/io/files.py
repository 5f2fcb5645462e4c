"""Atomic file writes: a reader never sees a half-written file.

``atomic_path(path)`` yields a temporary path in ``path``'s folder; when the block ends without
error the temporary file is renamed onto ``path`` (``os.replace``: atomic on one file system),
on any error it is removed and ``path`` is left as it was. ``atomic_write_text(path, text)``
writes, flushes and ``fsync``\\ s through it; HDF5 writers (:mod:`.recording`) open the
temporary path with h5py.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_text"]


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp"):
    """Yield a temporary ``Path`` next to ``path`` (its folder is created) and rename it onto
    ``path`` when the block succeeds; remove it when the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, flush, fsync, then rename."""
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
