"""Output files: one atomic write, and the video formats the project writes.

``atomic_output``: a file or folder appears at its path complete, or not at all; every
result, report, figure and checkpoint the project writes goes through it (``write_atomic``
and ``save_figure`` for the common cases), so a killed run never leaves a half-written file
that a stage's done-check would take for a finished one.

Torch-free and outside the layers (like ``compass.config``): every layer may import it.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

VIDEO_SUFFIXES = (".mp4", ".gif")
"""Video files ``compass.sim.viz.write_video`` writes (H.264 MP4 or GIF, by suffix)."""


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder and suffix), moved onto ``path`` on success.

    The caller writes a file there, or makes a folder there and fills it. When the block ends
    without an error the temporary replaces ``path`` with ``os.replace``; a folder already at
    ``path`` is removed first (``os.replace`` cannot replace a non-empty one). On any error,
    ``KeyboardInterrupt`` included, the temporary is removed, ``path`` is left as it was and
    the error propagates. Parent folders are created. The temporary is a hidden name unique to
    this process and call (``.<stem>.<pid>-<8 hex>.partial<suffix>``), so concurrent writers of
    one path never share it; the last to finish wins.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.partial{path.suffix}")
    try:
        yield tmp
        if tmp.is_dir() and path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through ``atomic_output``; returns ``path``."""
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return path


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """``fig.savefig`` (matplotlib) to ``path`` through ``atomic_output``; the format follows the suffix."""
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def merge_json(path: str | Path, new: dict[str, Any]) -> None:
    """Merge ``new``'s keys into the JSON object in ``path`` (created if missing), written atomically."""
    path = Path(path)
    old = json.loads(path.read_text()) if path.is_file() else {}
    write_atomic(path, json.dumps({**old, **new}, indent=2) + "\n")
