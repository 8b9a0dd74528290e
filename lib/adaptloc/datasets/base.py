"""The in-memory description every dataset adapter produces.

Adapters turn a dataset's own layout into a `Dataset`: reference images with intrinsics
and world-to-camera poses, query images per condition with intrinsics, ground-truth
query poses where known, and the folder image names are relative to.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..camera import Camera
from ..geometry import Pose


class DatasetError(ValueError):
    """A dataset's files are missing or malformed; the message names the file and the fix."""


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def first_names(names, k: int = 5) -> str:
    """The first `k` of `names` for an error message, '...' when there are more."""
    names = list(names)
    return ", ".join(names[:k]) + (" ..." if len(names) > k else "")


@dataclass(frozen=True)
class View:
    """One image: its name relative to the image root, intrinsics, and pose if known."""

    name: str
    camera: Camera
    pose: Pose | None = None  # world-to-camera


@dataclass
class Dataset:
    name: str
    root: Path
    image_root: Path
    references: list[View]
    queries: dict[str, list[View]]  # condition -> query views (pose = ground truth where known)
    target_conditions: list[str]
    # Optional separate pool the few-shot train/val images are drawn from (RobotCar CSC
    # training images); when absent they are drawn from the condition's queries.
    training_pool: dict[str, list[View]] = field(default_factory=dict)
    # Whether submission names keep the camera folder (RobotCar: 'rear/123.jpg') or are the
    # bare file name (Aachen: 'IMG_123.jpg'), as visuallocalization.net expects.
    submission_keeps_camera: bool = False
    # A place of one's own (datasets/colmap.py): submission names are the paths under the
    # condition's folder ('night/a/1.jpg' -> 'a/1.jpg'), so images in subfolders stay apart.
    submission_under_condition: bool = False
    # Where each image's intrinsics came from ('model', 'EXIF', 'config: night', ...), where
    # the adapter had a choice to make (a place of one's own); logged by the stages.
    camera_sources: dict[str, str] = field(default_factory=dict)
    # Too few target images for the few-shot split: they all become test queries, so the
    # pretrained network still localizes them, and adaptation stops (check_enough_kept).
    small_split_is_test: bool = False
    # The model's units in one metre: 1 for a model in metres; for a place mapped and not
    # aligned, where settings in metres are read from its scale (adaptloc.scale).
    units_per_metre: float = 1.0

    def __post_init__(self):
        self.check_submission_names()

    def check_submission_names(self) -> None:
        """Every query has its own submission name, across conditions too: one poses file
        holds them all (evaluation, the online stream's acceptance and its after-the-stream
        batch read poses by that name), so two that share one would overwrite each other."""
        seen: dict[str, str] = {}
        for views in (*self.queries.values(), *self.training_pool.values()):
            for v in views:
                other = seen.setdefault(self.submission_name(v.name), v.name)
                if other != v.name:
                    raise DatasetError(f"{self.image_root / other} and {self.image_root / v.name} share the submission name "
                                       f"{self.submission_name(v.name)!r}, so their poses cannot be told apart; rename one")

    @property
    def conditions(self) -> list[str]:
        return list(self.queries)

    def submission_name(self, name: str) -> str:
        if self.submission_under_condition:
            return name.split("/", 1)[-1]
        parts = name.split("/")
        return "/".join(parts[-2:]) if self.submission_keeps_camera else parts[-1]

    def has_ground_truth(self, condition: str) -> bool:
        views = self.queries.get(condition, [])
        return bool(views) and all(v.pose is not None for v in views)

    def all_views(self) -> dict[str, View]:
        views = {v.name: v for v in self.references}
        for group in (*self.queries.values(), *self.training_pool.values()):
            views.update({v.name: v for v in group})
        return views

    def view(self, name: str) -> View:
        try:
            return self.all_views()[name]
        except KeyError:
            raise DatasetError(f"{self.name}: no image named {name!r} under {self.image_root}") from None

    def summary(self) -> str:
        q = ", ".join(f"{c}: {len(v)}" for c, v in self.queries.items())
        return f"{self.name}: {len(self.references)} reference images; queries {q}; targets {self.target_conditions}"
