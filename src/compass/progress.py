"""Progress bars that read well on a terminal and in a log file."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any

from tqdm import tqdm

LOG_INTERVAL_S = 30.0
"""Seconds between progress lines when stderr is not a terminal (``nohup``, CI logs)."""


def progress_bar(iterable: Iterable[Any] | None = None, show: bool = True, **kwargs: Any) -> tqdm:
    """A tqdm bar: live on a terminal, one update every 30 s in a log file, none if not ``show``.

    In a log file (stderr not a terminal) every bar keeps its last line, so a log of
    ``compass pipeline`` shows each stage's and each evaluation cell's progress and time.
    """
    if not show:
        return tqdm(iterable, disable=True, **kwargs)
    if sys.stderr.isatty():
        return tqdm(iterable, **kwargs)
    kwargs["leave"] = True  # a log keeps each bar's last line (a terminal may clear it)
    return tqdm(iterable, mininterval=LOG_INTERVAL_S, maxinterval=LOG_INTERVAL_S, **kwargs)
