"""Atomic file output: a reader never sees a half-written file.

    with atomic_path("metrics.json") as tmp:   # a temporary path beside the target
        tmp.write_text(text)                    # (or np.savez(tmp), fig.savefig(tmp), ...)
    # renamed into place only if the block succeeded; removed otherwise

    write_text("out.csv", text)                 # the same for a whole text

The temporary file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
A missing folder or an OS error is a TestbedError naming the path (field ``out``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from testbed.errors import TestbedError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``path`` (ending in ``suffix``, e.g. ".png" for tools
    that pick a format by extension); rename it onto ``path`` when the block succeeds."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise TestbedError(f"cannot write {path}: folder {parent} does not exist", "out")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=suffix or ".tmp")
    except OSError as exc:
        raise TestbedError(f"cannot write {path}: {exc.strerror}", "out") from exc
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise TestbedError(f"cannot write {path}: {exc.strerror or exc}", "out") from exc
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_target(path: str | Path) -> Path:
    """Refuse, before any work, an output file that cannot be written: a missing or read-only
    folder, or a folder in its place."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise TestbedError(f"cannot write {path}: folder {parent} does not exist", "out")
    if path.is_dir():
        raise TestbedError(f"cannot write {path}: it is a folder", "out")
    if not os.access(parent, os.W_OK):
        raise TestbedError(f"cannot write {path}: folder {parent} is not writable", "out")
    return path


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
