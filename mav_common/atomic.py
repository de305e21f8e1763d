"""Files replaced whole or not at all, so that a killed process never leaves half of one."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path


def replace_whole(path: Path, save: Callable[[Path], object]) -> None:
    """``save`` writes a temporary file beside ``path`` (with its suffix, which some writers
    insist on); it is fsynced and renamed over ``path``, with the mode of a file the process
    creates (its umask), not the temporary's owner-only one."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        save(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def replace_text(path: Path, text: str) -> None:
    replace_whole(path, lambda tmp: tmp.write_text(text))


def create_dir_whole(path: Path, fill: Callable[[Path], object]) -> None:
    """``fill`` writes into a temporary folder beside ``path``, which is then renamed to it
    (over an empty folder, if one is there), so that ``path`` never holds half of what
    ``fill`` writes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}."))
    try:
        fill(tmp)
        os.chmod(tmp, 0o777 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    """The process's umask (reading it means setting it, so it is set back at once)."""
    umask = os.umask(0)
    os.umask(umask)
    return umask
