"""Poses in the visuallocalization.net submission format.

One line per image: `name qw qx qy qz tx ty tz`, world-to-camera, quaternion w first.
Blank lines and lines starting with '#' are ignored.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import logger
from ..geometry import Pose
from .files import atomic_write, token_lines

# Written poses carry 10 significant digits; other tools' 6 decimals stay within this.
UNIT_TOLERANCE = 1e-5


class PoseFileError(ValueError):
    pass


def read_poses(path: Path) -> dict[str, Pose]:
    """Poses by name; quaternions slightly off unit norm are normalised with a warning, zero,
    non-finite or far-off ones are an error naming the file and line."""
    path = Path(path)
    poses: dict[str, Pose] = {}
    off: list[tuple[int, float]] = []  # (line, norm) of quaternions normalised here
    for lineno, tokens in token_lines(path):
        line = " ".join(tokens)
        if len(tokens) != 8:
            raise PoseFileError(
                f"{path}:{lineno}: expected 'name qw qx qy qz tx ty tz' (8 fields), got {len(tokens)}: {line!r}"
            )
        try:
            values = [float(v) for v in tokens[1:]]
        except ValueError:
            raise PoseFileError(f"{path}:{lineno}: non-numeric pose in {line!r}") from None
        if tokens[0] in poses:
            raise PoseFileError(f"{path}:{lineno}: duplicate image name {tokens[0]!r}")
        q = np.array(values[:4])
        norm = np.linalg.norm(q)
        if not np.isfinite(values).all() or norm < 1e-6:
            raise PoseFileError(
                f"{path}:{lineno}: {'non-finite' if not np.isfinite(values).all() else 'zero'} pose values in "
                f"{line!r}: the quaternion qw qx qy qz must be a rotation; fix or remove the line"
            )
        if abs(norm - 1) > 0.1:
            raise PoseFileError(
                f"{path}:{lineno}: quaternion of norm {norm:.3g} in {line!r} is no rotation; "
                "is the line 'name qw qx qy qz tx ty tz'?"
            )
        if abs(norm - 1) > UNIT_TOLERANCE:
            off.append((lineno, norm))
        poses[tokens[0]] = Pose.from_qvec(q / norm, values[4:])
    if off:
        logger.warning(
            "%s: %d quaternions are not of unit norm (line %d: %.6f, ...); normalised",
            path, len(off), off[0][0], off[0][1],
        )
    return poses


def write_poses(poses: dict[str, Pose], path: Path) -> Path:
    """Write atomically (temporary name, then rename)."""
    with atomic_write(path) as tmp, open(tmp, "w") as f:
        for name, pose in poses.items():
            q, t = pose.qvec, pose.t
            f.write(f"{name} " + " ".join(f"{v:.10g}" for v in (*q, *t)) + "\n")
    return Path(path)
