"""Feature extraction to an HDF5 file in hloc's layout, with the starting network or, per
condition, with the network adapted for it."""
from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm import tqdm

from . import logger
from .io.h5 import atomic_h5, write_features
from .io.images import read_image
from .memory import trim_heap


def extract_features(extractor, image_root: Path, names: list[str], output: Path, attrs: dict | None = None) -> Path:
    """Extract `names` (relative to `image_root`) with `extractor` into `output`.

    extractor: has `.name` and `.extract(image: H×W×3 uint8) -> Features`.
    The file is written under a temporary name and renamed when every image is done.
    """
    return extract_groups([(extractor, names)], image_root, output, dict(attrs or {}, backbone=extractor.name))


# Images between two trims of the heap: a trim costs a few page faults more on the next
# images (trimming after every image made extraction ~30 % slower); 32 bound the growth
# to ~250 MB.
TRIM_EVERY = 32


def extract_groups(groups: list[tuple[object, list[str]]], image_root: Path, output: Path, attrs: dict | None = None) -> Path:
    """Several (extractor, names) groups into one file, e.g. each query condition with the
    network adapted to it. An extractor may be a callable returning one, so a model is
    loaded only when its group starts. `attrs` name the backbone and what made the file."""
    image_root, output = Path(image_root), Path(output)
    total = sum(len(n) for _, n in groups)
    n_keypoints = n_written = 0
    with atomic_h5(output, dict(stage="features", num_images=total, **(attrs or {}))) as f:
        for extractor, names in groups:
            extractor = extractor() if callable(extractor) else extractor
            for name, features in tqdm(zip(names, _extract_all(extractor, image_root, names)), total=len(names),
                                       desc=f"{extractor.name} features", unit="img"):
                write_features(f, name, features)
                n_written += 1
                if n_written % TRIM_EVERY == 0:  # else the process grows by ~8 MB an image (adaptloc.memory)
                    trim_heap()
                n_keypoints += len(features.keypoints)
    logger.info("%d images, %.0f keypoints per image -> %s", total, n_keypoints / max(total, 1), output)
    return output


def _extract_all(extractor, image_root: Path, names: list[str]) -> Iterator:
    """Features of `names` in order. An extractor with `processes` > 1 (SIFT: one core per
    image in COLMAP) runs in that many forked workers, each inheriting its copy (nothing
    is pickled); networks run here, on torch's threads. (fork, not spawn: a spawned
    worker would re-run the Snakemake script that called us.)"""
    processes = min(getattr(extractor, "processes", 1), len(names))
    if processes <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        for name in names:
            yield extractor.extract(read_image(image_root / name))
        return
    with ProcessPoolExecutor(processes, multiprocessing.get_context("fork"), initializer=_start_worker, initargs=(extractor,)) as pool:
        yield from pool.map(_extract_in_worker, [image_root / n for n in names])


_worker_extractor = None


def _start_worker(extractor) -> None:
    global _worker_extractor
    _worker_extractor = extractor


def _extract_in_worker(path: Path):
    return _worker_extractor.extract(read_image(path))


def model_for_condition(condition: str, target_conditions: list[str]) -> str:
    """The target condition whose adapted model localizes `condition`'s queries: its own,
    or the first target condition's for the others (one model deployed for every query)."""
    return condition if condition in target_conditions else target_conditions[0]


def extract_adapted(*, dataset: dict, backbone: str, options: dict, device: str, names: dict[str, list[str]],
                    models: dict[str, Path], output: Path, attrs: dict) -> Path:
    """Queries of every condition (`names`), each extracted with the model adapted for it."""
    from .backbones import LearnedExtractor, build_backbone
    from .datasets import load_dataset
    from .training import load_trainable

    ds = load_dataset(**dataset)
    net = build_backbone(backbone, options, device)
    extractor = LearnedExtractor(net, options["max_keypoints"])

    def with_model(condition):
        def load():
            path = models[model_for_condition(condition, ds.target_conditions)]
            meta = load_trainable(net, path)
            logger.info("%s queries: %s (step %s)", condition, path, meta.get("step"))
            return extractor
        return load

    groups = [(with_model(c), n) for c, n in names.items()]
    return extract_groups(groups, ds.image_root, output, dict(attrs, backbone=net.name, models={c: str(p) for c, p in models.items()}))
