"""Atomic file writes: a reader, or a run killed at any moment, sees the old file or the new
one, never a part of one.

Every file the project writes that a later step reads goes through :func:`save_atomic`: the
content is written to a temporary file in the same folder (named ``<stem>.tmp<suffix>``, which
no reader picks up as a model or record), flushed to disk, renamed over the target
(``os.replace``, atomic on POSIX), and the folder entry is flushed too, so that the rename
survives a power loss. A write that fails (a full disk, a read-only folder) raises
:class:`WriteError` naming the target; the target keeps its previous version.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "TMP_INFIX",
    "WriteError",
    "copy_atomic",
    "save_atomic",
    "write_json_atomic",
    "write_text_atomic",
]

TMP_INFIX = ".tmp"
"""Infix of the temporary files (``best_model.tmp.zip``); never a file a reader should take
(``sagin.evaluate`` skips them)."""


class WriteError(OSError):
    """A file :func:`save_atomic` could not write: ``filename`` is the target (not the
    temporary file, which is gone), ``errno``/``strerror`` the cause (``ENOSPC``: the disk is
    full). The target, if it existed, is intact."""


def save_atomic(path: str | Path, save: Callable[[Path], object], unique: bool = False) -> Path:
    """Write ``path`` through ``save``, atomically.

    :param save: writes a file at the path it is given (e.g. SB3's ``model.save``, which keeps
        the ``.zip`` suffix of the temporary name).
    :param unique: a temporary name of this writer's own (process id and a random token), for
        files that several processes may write at once (the last rename wins).
    :return: ``path``.
    :raises WriteError: the file could not be written (the writer's ``OSError`` as its cause).
    """
    path = Path(path)
    tag = f".{os.getpid()}-{secrets.token_hex(4)}" if unique else ""
    tmp = path.with_name(f"{path.stem}{tag}{TMP_INFIX}{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            save(tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)  # the rename itself survives a power loss
        finally:
            os.close(dir_fd)
    except WriteError:
        raise
    except OSError as exc:
        raise WriteError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """:func:`save_atomic` of a text file."""
    return save_atomic(path, lambda tmp: tmp.write_text(text))


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """:func:`save_atomic` of ``data`` as indented JSON (``str`` for what JSON cannot hold)."""
    return write_text_atomic(path, json.dumps(data, indent=2, default=str))


def copy_atomic(src: str | Path, dst: str | Path) -> Path:
    """:func:`save_atomic` of a copy of ``src`` at ``dst`` (folders created)."""
    return save_atomic(dst, lambda tmp: shutil.copyfile(src, tmp))
