"""Writing files: atomically, and only when the content changes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write_text(path: Path, text: str):
    """Write ``text`` to ``path`` through a temporary file and a rename: never half a file.

    The file is mode 0644 (a temporary file is 0600), so that a tool run as another user (Vivado on a
    shared build machine) can read what famnn generated.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_if_changed(path: Path, text: str):
    """Write atomically, but leave an identical file untouched (simulator builds go by timestamps)."""
    path = Path(path)
    if not (path.exists() and path.read_text() == text):
        atomic_write_text(path, text)
