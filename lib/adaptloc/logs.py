"""Per-rule log files: the package logger also writes to the rule's `log:` file."""
from __future__ import annotations

import contextlib
import logging
from pathlib import Path

from . import logger
from .reproducibility import log_state


@contextlib.contextmanager
def log_to_file(path: Path | str | None):
    """Copy the adaptloc logger's records into `path` for the duration of the block."""
    if not path:
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path, mode="w")
    handler.setFormatter(logging.Formatter("[%(asctime)s %(levelname)s] %(message)s", "%Y/%m/%d %H:%M:%S"))
    logger.addHandler(handler)
    try:
        log_state()
        yield
    except Exception:
        logger.exception("failed")
        raise
    finally:
        logger.removeHandler(handler)
        handler.close()
