"""Atomic file writes: nothing a user made is left half-written."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import torch

#: A temporary file of an atomic write older than this (seconds) was left by a killed process.
STALE_AFTER_S = 3600.0


def remove_stale_temporaries(path: Path) -> int:
    """Delete the temporaries that killed writers of ``path`` left behind (older than :data:`STALE_AFTER_S`)."""
    removed = 0
    for tmp in path.parent.glob(f"{path.name}*.tmp"):
        try:
            if time.time() - tmp.stat().st_mtime > STALE_AFTER_S:
                tmp.unlink()
                removed += 1
        except OSError:  # another process removed or replaced it meanwhile
            pass
    return removed


def atomic_torch_save(payload, path) -> Path:
    """``torch.save`` to a temporary file in the target directory, fsync, then rename over ``path``.

    Temporaries of earlier writes to ``path`` that a kill left behind are removed first.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(payload, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
