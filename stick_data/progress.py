"""One progress bar for every long job (conversion, checks, recording, training).

On a terminal it redraws ten times a second; written to a log (CI, ``make demo > log``) it updates every
``LOG_INTERVAL_S`` seconds, so a log gets a few lines per job instead of thousands of redraws.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm

LOG_INTERVAL_S = 30.0


def progress_bar(iterable: Any = None, **kwargs: Any) -> tqdm:
    """``tqdm`` on stderr, with ``mininterval`` set by whether stderr is a terminal."""
    stream = kwargs.setdefault("file", sys.stderr)
    if not (hasattr(stream, "isatty") and stream.isatty()):
        kwargs.setdefault("mininterval", LOG_INTERVAL_S)
        kwargs.setdefault("maxinterval", LOG_INTERVAL_S * 2)
    return tqdm(iterable, **kwargs)
