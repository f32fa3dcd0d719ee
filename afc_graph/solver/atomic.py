"""Atomic file writes, so that nothing a user made is left half-written, and content checksums."""

from __future__ import annotations

import hashlib
import json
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


def content_checksum(obj) -> str:
    """SHA-256 over a nested structure of dicts, lists, tuples, tensors and JSON scalars: every key, every
    tensor's dtype, shape and bytes, every scalar's value. Equal content gives an equal checksum whatever the
    order of a dict's keys."""
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()


def _feed(h, obj) -> None:
    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        h.update(f"T{t.dtype}{tuple(t.shape)}:".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(obj, dict):
        h.update(f"D{len(obj)}:".encode())
        for key in sorted(obj, key=repr):
            h.update(f"{key!r}=".encode())
            _feed(h, obj[key])
    elif isinstance(obj, (list, tuple)):
        h.update(f"L{len(obj)}:".encode())
        for item in obj:
            _feed(h, item)
    else:
        h.update(f"S{json.dumps(obj, allow_nan=True)};".encode())
