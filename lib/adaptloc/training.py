"""Few-shot adaptation of a backbone's trainable part with the four losses.

Source descriptors and scores come from the fixed reference features; target images run
through the frozen trunk once (cached) and through the trainable head every step, and
are sampled exactly as the extractor samples them. Adam on the trainable part only,
batches of `batch_size` image pairs at full resolution; the validation loss is measured
every `val_every` steps (and before the first) and the checkpoint with the lowest one is
kept, so a run that never beats the starting network keeps the starting network.
"""
from __future__ import annotations

import csv
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from tqdm import tqdm

from . import logger
from .backbones.base import Backbone
from .correspondences import PairCorrespondences
from .io.images import read_image
from .losses import LOSSES, auto_weight, cd_sos_loss, corres_loss, softmatch_loss, vw_coral_loss


@dataclass
class TrainingOptions:
    lr: float = 1e-4
    steps: int = 300
    seed: int = 0
    batch_size: int = 10
    val_every: int = 50
    max_correspondences: int = 512  # per pair and step, sampled at random
    safe_radius: float = 32.0  # pixels: hardest negatives lie outside it
    margin: float = 1.0
    negatives: str = "target"  # target | both (D2-Net's min over both images)
    softmatch_temperature: float = 0.02
    max_detections: int = 1024  # detected target features of the SoftMatch heatmap
    min_word_samples: int = 8  # visual words with fewer correspondences are skipped


class TrainingError(RuntimeError):
    pass


@dataclass
class Pair:
    """One (source, target) image pair as tensors on the training device."""

    target: str
    src_desc: torch.Tensor  # N×D fixed source descriptors
    src_scores: torch.Tensor  # N
    src_xy: torch.Tensor  # N×2 source pixels
    tgt_xy: torch.Tensor  # N×2 network-input pixels of the target
    words: torch.Tensor  # N
    ref_desc: torch.Tensor  # K×D every keypoint of the reference image (source negatives)
    ref_xy: torch.Tensor  # K×2


class TargetCache:
    """Frozen-trunk outputs of each target image, computed once (the trunk never changes)."""

    def __init__(self, backbone: Backbone, image_root: Path, names: list[str]):
        self.trunks, self.scales = {}, {}
        for name in tqdm(sorted(set(names)), desc="frozen trunk", unit="img"):
            x, scale = backbone.preprocess(read_image(Path(image_root) / name))
            with torch.no_grad():
                self.trunks[name] = backbone.trunk(x)
            self.scales[name] = scale


def load_pairs(pairs: list[PairCorrespondences], features_path: Path, cache: TargetCache, device) -> list[Pair]:
    out = []
    with h5py.File(features_path, "r") as f:
        for p in pairs:
            g = f[p.reference]
            desc = torch.from_numpy(g["descriptors"][()].T.astype(np.float32))
            xy = torch.from_numpy(g["keypoints"][()].astype(np.float32))
            scores = torch.from_numpy(g["scores"][()].astype(np.float32))
            idx = torch.from_numpy(p.source_keypoint.astype(np.int64))
            scale = torch.from_numpy(cache.scales[p.target].astype(np.float32))
            out.append(Pair(
                p.target, desc[idx].to(device), scores[idx].to(device), xy[idx].to(device),
                (torch.from_numpy(p.target_xy.astype(np.float32)) / scale).to(device),
                torch.from_numpy(p.word.astype(np.int64)).to(device), desc.to(device), xy.to(device)))
    return out


def batch_losses(backbone: Backbone, batch: list[Pair], cache: TargetCache, opts: TrainingOptions,
                 names: set[str], generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """Each requested loss on one batch of pairs. Correspondences are subsampled to
    `max_correspondences` per pair (at random with `generator`, else the first ones)."""
    # Targets in batch order (not a set's hash order): the order gradients are summed in
    # must not change between runs, or the same seed trains a different network.
    dense = {t: backbone.head(cache.trunks[t]) for t in dict.fromkeys(p.target for p in batch)}
    corres, soft, detected = [], [], {}
    src_all, tgt_all, words_all = [], [], []
    for p in batch:
        n = len(p.src_desc)
        keep = torch.randperm(n, generator=generator)[: opts.max_correspondences] if generator is not None else torch.arange(min(n, opts.max_correspondences))
        keep = keep.to(p.src_desc.device)
        d = dense[p.target]
        tgt_desc, tgt_scores = backbone.sample(d, p.tgt_xy[keep])
        src_desc = p.src_desc[keep]
        if "corres" in names:
            neg_desc = d.descriptors[0].reshape(d.descriptors.shape[1], -1).T
            both = opts.negatives == "both"
            corres.append(corres_loss(
                src_desc, tgt_desc, p.src_scores[keep], tgt_scores, p.tgt_xy[keep], neg_desc, backbone.grid_positions(d),
                opts.safe_radius, opts.margin, opts.negatives,
                src_pos=p.src_xy[keep] if both else None, neg_src_desc=p.ref_desc if both else None, neg_src_pos=p.ref_xy if both else None,
                neg_tgt_grid=tuple(d.descriptors.shape[-2:])))
        if "softmatch" in names:
            if p.target not in detected:  # a batch holds several pairs of one target: detect once
                with torch.no_grad():
                    det_xy, _ = backbone.detect(d, opts.max_detections)[0]
                detected[p.target] = det_xy, backbone.sample(d, det_xy)[0]
            det_xy, det_desc = detected[p.target]
            soft.append(softmatch_loss(src_desc, det_desc, det_xy, p.tgt_xy[keep], d.input_size, opts.softmatch_temperature))
        src_all.append(src_desc)
        tgt_all.append(tgt_desc)
        words_all.append(p.words[keep])
    out = {}
    if corres:
        out["corres"] = torch.stack(corres).mean()
    if soft:
        out["softmatch"] = torch.stack(soft).mean()
    src, tgt, words = torch.cat(src_all), torch.cat(tgt_all), torch.cat(words_all)
    if "vw_coral" in names:
        out["vw_coral"] = vw_coral_loss(src, tgt, words, opts.min_word_samples)[0]
    if "cd_sos" in names:
        out["cd_sos"] = cd_sos_loss(src, tgt, words, opts.min_word_samples)[0]
    return out


def batches(pairs: list, size: int, rng: np.random.Generator | None = None) -> list[list]:
    order = rng.permutation(len(pairs)) if rng is not None else np.arange(len(pairs))
    return [[pairs[i] for i in order[k : k + size]] for k in range(0, len(pairs), size)]


def loss_statistics(backbone: Backbone, pairs: list[Pair], cache: TargetCache, opts: TrainingOptions) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation of every loss over the training batches under the
    current (starting) network: the input of λ = 1 / (4 (μ + 3σ))."""
    values = {name: [] for name in LOSSES}
    with torch.no_grad():
        for batch in tqdm(batches(pairs, opts.batch_size, np.random.default_rng(opts.seed)), desc="loss statistics", unit="batch"):
            for name, v in batch_losses(backbone, batch, cache, opts, set(LOSSES)).items():
                values[name].append(float(v))
    return {name: (float(np.mean(v)), float(np.std(v))) for name, v in values.items()}


def resolve_weights(weights: dict[str, float | str], statistics: dict[str, tuple[float, float]] | None) -> dict[str, float]:
    """Numeric λ per loss; 'auto' from the loss statistics."""
    out = {}
    for name, w in weights.items():
        if name not in LOSSES:
            raise ValueError(f"unknown loss {name!r}; expected one of {LOSSES}")
        if w == "auto":
            if statistics is None:
                raise ValueError(f"loss {name} has weight 'auto' but no loss statistics were given")
            out[name] = auto_weight(*statistics[name])
        else:
            out[name] = float(w)
    return out


def evaluate(backbone, pairs, cache, opts, weights) -> dict[str, float]:
    sums = {n: 0.0 for n in weights}
    count = 0
    with torch.no_grad():
        for batch in batches(pairs, opts.batch_size):
            for n, v in batch_losses(backbone, batch, cache, opts, set(weights)).items():
                sums[n] += float(v) * len(batch)
            count += len(batch)
    means = {n: s / max(count, 1) for n, s in sums.items()}
    means["total"] = sum(weights[n] * means[n] for n in weights)
    return means


def save_trainable(backbone: Backbone, path: Path, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    state = {k: v.detach().cpu().clone() for k, v in backbone.trainable_module().state_dict().items()}
    torch.save({"backbone": backbone.name, "state_dict": state, **meta}, tmp)
    os.replace(tmp, path)


def load_trainable(backbone: Backbone, path: Path) -> dict:
    """Load an adapted trainable part into `backbone`; returns the checkpoint's metadata."""
    ckpt = torch.load(path, map_location=backbone.device, weights_only=False)
    if ckpt.get("backbone") != backbone.name:
        raise ValueError(f"{path}: a {ckpt.get('backbone')} checkpoint cannot be loaded into {backbone.name}")
    backbone.trainable_module().load_state_dict(ckpt["state_dict"])
    return {k: v for k, v in ckpt.items() if k != "state_dict"}


LOG_COLUMNS = ["step", "split", *LOSSES, "total", "wall_time_s"]


def train(backbone: Backbone, train_pairs: list[Pair], val_pairs: list[Pair], cache: TargetCache,
          weights: dict[str, float], opts: TrainingOptions, model_path: Path, log_path: Path) -> Path:
    """Adapt `backbone.trainable_module()`; writes the best checkpoint (lowest validation
    loss; training loss when there are no validation pairs) and the training log."""
    if not train_pairs:
        raise TrainingError("no training pairs: no kept training image has covisible reference images")
    torch.manual_seed(opts.seed)
    generator = torch.Generator().manual_seed(opts.seed)
    rng = np.random.default_rng(opts.seed)
    optimizer = torch.optim.Adam(backbone.trainable_parameters(), lr=opts.lr)
    rows, start = [], time.perf_counter()
    model_path, log_path = Path(model_path), Path(log_path)
    select = val_pairs or train_pairs

    def validate(step):
        v = evaluate(backbone, select, cache, opts, weights)
        rows.append({"step": step, "split": "val" if val_pairs else "train-eval", **v, "wall_time_s": time.perf_counter() - start})
        return v["total"]

    best = validate(0)
    save_trainable(backbone, model_path, dict(step=0, val_loss=best, weights=weights))
    best_step, epoch = 0, []
    for step in tqdm(range(1, opts.steps + 1), desc="training", unit="step"):
        if not epoch:
            epoch = batches(train_pairs, opts.batch_size, rng)
        batch = epoch.pop()
        losses = batch_losses(backbone, batch, cache, opts, set(weights), generator)
        total = sum(weights[n] * losses[n] for n in weights)
        bad = [n for n, v in {**losses, "total": total}.items() if not torch.isfinite(v)]
        if bad:
            # Snakemake deletes a failed job's outputs: keep the last good checkpoint beside them.
            kept = model_path.with_name("last_good.pt")
            shutil.copyfile(model_path, kept)
            _write_log(rows, log_path.with_name("last_good_training_log.csv"))
            raise TrainingError(f"non-finite loss {', '.join(bad)} at step {step}; the checkpoint of step {best_step} is kept in {kept}")
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        rows.append({"step": step, "split": "train", **{n: float(v.detach()) for n, v in losses.items()}, "total": float(total.detach()),
                     "wall_time_s": time.perf_counter() - start})
        if step % opts.val_every == 0 or step == opts.steps:
            v = validate(step)
            if v < best:
                best, best_step = v, step
                save_trainable(backbone, model_path, dict(step=step, val_loss=v, weights=weights))
    _write_log(rows, log_path)
    logger.info("best validation loss %.5f at step %d of %d (step 0 = the starting network)", best, best_step, opts.steps)
    return model_path


def _write_log(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, LOG_COLUMNS, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else v) for k, v in r.items()})
    os.replace(tmp, path)
