"""The two ways every stage touches a file: writing it atomically, and reading a text file
of whitespace-separated tokens."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_write(path: Path | str) -> Iterator[Path]:
    """A temporary path beside `path` to write to; renamed to `path` when the block ends
    without error and removed otherwise, so a failed or killed stage never leaves a
    half-written output (the fixed name lets the next run overwrite what a kill left)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def token_lines(path: Path | str) -> Iterator[tuple[int, list[str]]]:
    """(line number, tokens) of every line of a text file that is neither blank nor a
    `#` comment."""
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            tokens = line.split()
            if tokens and not tokens[0].startswith("#"):
                yield lineno, tokens
