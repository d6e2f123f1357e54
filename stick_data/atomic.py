"""Whole-file writes that never leave a half-written file under the final name."""

from __future__ import annotations

import io
import os
from pathlib import Path


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write to a hidden temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def torch_save_atomic(path: str | os.PathLike, payload: object) -> Path:
    """``torch.save`` through memory (the archive's inner name then does not depend on the path)."""
    import torch

    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return write_bytes_atomic(path, buffer.getvalue())


def replace_folder(tmp: str | os.PathLike, final: str | os.PathLike) -> Path:
    """Rename a finished temporary folder to its final name. An older folder there is moved aside
    first and deleted after, so no moment shows a broken or half-written folder under ``final``."""
    import shutil
    import uuid

    tmp, final = Path(tmp), Path(final)
    old = None
    if final.exists():
        old = final.parent / f".{final.name}.old-{uuid.uuid4().hex[:8]}"
        os.rename(final, old)
    os.rename(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return final
