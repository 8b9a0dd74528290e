"""Few-shot adaptation of a backbone's trainable part with the four losses.

Source descriptors and scores come from the fixed reference features; target images run
through the frozen trunk once (cached) and through the trainable head every step, and
are sampled exactly as the extractor samples them. Adam on the trainable part only,
batches of `batch_size` image pairs at full resolution.

Every `val_every` steps (and before the first) the validation images are scored twice:
by the losses, on the same seeded subsets at every validation, and by what the method is
for, matching (`matching_quality`: correct mutual nearest-neighbour matches between the
detected target features and the reference image). The checkpoint kept is the best by
`select_by`; step 0 takes part, so a run that never beats the starting network keeps the
starting network. `patience` validations without improvement end the run early. The
checkpoint reaches its final path only when training has finished.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from . import logger
from .backbones.base import Backbone
from .correspondences import PairCorrespondences
from .io.checkpoints import CheckpointFileError, load_checkpoint
from .io.files import atomic_write
from .io.h5 import REBUILD, open_h5
from .io.images import read_image
from .losses import LOSSES, auto_weight, cd_sos_loss, corres_loss, softmatch_loss, vw_coral_loss
from .matching import mutual_nearest_neighbours
from .reductions import row_max


SCORE_WEIGHTS = ("paper", "detached", "reference", "uniform")
# Training options that are no TrainingOptions field: they choose the training data
# (`shots`) or the loss weights (`weighting`), and are used by the adaptation stage.
DATA_KEYS = ("shots", "shots_seed", "weighting")
SELECT_BY = ("matches", "loss")


@dataclass
class LossOptions:
    """What the losses of a batch depend on: every field from the validated config (its
    schema, `training`, holds the defaults and their reasons)."""

    seed: int
    batch_size: int
    max_correspondences: int  # per pair and step, sampled at random
    safe_radius: float  # pixels: hardest negatives lie outside it
    margin: float
    negatives: str  # both (D2-Net's min over both images) | target (the paper's text)
    score_weights: str  # see SCORE_WEIGHTS and `triplet_weights`
    softmatch_temperature: float
    max_detections: int | None  # SoftMatch's detected target features; None: max_keypoints
    max_keypoints: int  # the backbone's test-time number of keypoints
    min_word_samples: int  # visual words with fewer correspondences are skipped

    def __post_init__(self):
        if self.score_weights not in SCORE_WEIGHTS:
            raise ValueError(f"score_weights must be one of {SCORE_WEIGHTS}, got {self.score_weights!r}")

    @classmethod
    def from_options(cls, options: dict, max_keypoints: int):
        """From a method's resolved training options (adaptloc.methods) and its backbone's
        keypoint budget. The keys that choose the data or the weights (`DATA_KEYS`) are
        used by the adaptation stage; any other unknown key is an error, not dropped."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known - set(DATA_KEYS))
        if unknown:
            raise ValueError(f"unknown training options {unknown}; expected some of {sorted(known)}")
        return cls(**{k: v for k, v in options.items() if k in known and k != "max_keypoints"}, max_keypoints=max_keypoints)

    @property
    def detections(self) -> int:
        return self.max_detections or self.max_keypoints


@dataclass
class TrainingOptions(LossOptions):
    """The losses' options and how to optimise and select the network."""

    lr: float
    steps: int
    val_every: int
    patience: int  # validations without improvement before stopping; 0: run every step
    select_by: str  # matches | loss
    match_threshold: float  # pixels: a match this close to the true position is correct

    def __post_init__(self):
        super().__post_init__()
        if self.select_by not in SELECT_BY:
            raise ValueError(f"select_by must be one of {SELECT_BY}, got {self.select_by!r}")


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
    src_index: torch.Tensor  # N: keypoint of each correspondence in ref_desc / ref_xy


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
    with open_h5(features_path) as f:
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
                torch.from_numpy(p.word.astype(np.int64)).to(device), desc.to(device), xy.to(device), idx.to(device)))
    return out


def triplet_weights(src_scores: torch.Tensor, tgt_scores: torch.Tensor, rule: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The per-correspondence score pair that weights the triplet loss.

    paper: s^S · s^T as D2-Net, with the gradient through the target score, which trains
      the reliability with the descriptors; with the correspondence loss alone the
      optimiser can also lower the loss by lowering the score of hard correspondences
      (measured on the demo: the paper's fine-tuning drove XFeat's reliability from 0.26
      to 0.014 with no better descriptors). detached: the same weights, no gradient
      through s^T. reference: the fixed reference score only. uniform: all alike.
    """
    if rule == "paper":
        return src_scores, tgt_scores
    if rule == "detached":
        return src_scores, tgt_scores.detach()
    if rule == "reference":
        return src_scores, torch.ones_like(tgt_scores)
    if rule == "uniform":
        return torch.ones_like(src_scores), torch.ones_like(tgt_scores)
    raise ValueError(f"score_weights must be one of {SCORE_WEIGHTS}, got {rule!r}")


def batch_losses(backbone: Backbone, batch: list[Pair], cache: TargetCache, opts: LossOptions,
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
            src_w, tgt_w = triplet_weights(p.src_scores[keep], tgt_scores, opts.score_weights)
            corres.append(corres_loss(
                src_desc, tgt_desc, src_w, tgt_w, p.tgt_xy[keep], neg_desc, backbone.grid_positions(d),
                opts.safe_radius, opts.margin, opts.negatives,
                src_pos=p.src_xy[keep] if both else None, neg_src_desc=p.ref_desc if both else None, neg_src_pos=p.ref_xy if both else None,
                neg_tgt_grid=tuple(d.descriptors.shape[-2:]), neg_tgt_gather=lambda idx, d=d: backbone.negative_descriptors(d, idx)))
        if "softmatch" in names:
            if p.target not in detected:  # a batch holds several pairs of one target: detect once
                with torch.no_grad():
                    det_xy, _ = backbone.detect(d, opts.detections)[0]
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


@dataclass
class LossStatistics:
    """One loss under the starting network over the training batches."""

    mean: float
    std: float
    grad_norm: float  # mean ‖∇θ L‖ over the batches, θ the trainable part


def loss_statistics(backbone: Backbone, pairs: list[Pair], cache: TargetCache, opts: LossOptions) -> dict[str, LossStatistics]:
    """Every loss over the training batches under the current (starting) network, on the
    seeded random subsets training draws: the inputs of both weightings (`resolve_weights`)."""
    values = {name: [] for name in LOSSES}
    norms = {name: [] for name in LOSSES}
    params = backbone.trainable_parameters()
    generator = torch.Generator().manual_seed(opts.seed)
    for batch in tqdm(batches(pairs, opts.batch_size, np.random.default_rng(opts.seed)), desc="loss statistics", unit="batch"):
        losses = batch_losses(backbone, batch, cache, opts, set(LOSSES), generator)
        for k, (name, v) in enumerate(losses.items()):
            grads = torch.autograd.grad(v, params, retain_graph=k < len(losses) - 1, allow_unused=True)
            norms[name].append(float(torch.sqrt(sum((g * g).sum() for g in grads if g is not None))))
            values[name].append(float(v.detach()))
    return {name: LossStatistics(float(np.mean(values[name])), float(np.std(values[name])), float(np.mean(norms[name])))
            for name in LOSSES}


WEIGHTINGS = ("paper", "gradient")


def resolve_weights(weights: dict[str, float | str], statistics: dict[str, LossStatistics] | None,
                    weighting: str = "paper") -> dict[str, float]:
    """Numeric λ per loss. A number stays; 'auto' comes from the loss statistics:

    paper:    λ_k = 1 / (4 (μ_k + 3σ_k)) (`losses.auto_weight`): balances loss values.
    gradient: λ_k = Ḡ / g_k, g_k = ‖∇θ L_k‖ at the start, Ḡ = mean over the auto losses
              of λ^paper_j g_j: every auto term starts with the same gradient norm, and
              their sum equals the paper weighting's (so the learning rate means the same).
              Measured on the demo: under the paper's λ the regularisers' gradients are
              5–9× the correspondence loss's, which then never drives training.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    unknown = [n for n in weights if n not in LOSSES]
    if unknown:
        raise ValueError(f"unknown loss {unknown[0]!r}; expected one of {LOSSES}")
    weights = {n: weights[n] for n in LOSSES if n in weights}  # summed in this order, whatever the config's
    auto = [n for n, w in weights.items() if w == "auto"]
    if auto and statistics is None:
        raise ValueError(f"loss {auto[0]} has weight 'auto' but no loss statistics were given")
    out = {n: float(w) for n, w in weights.items() if w != "auto"}
    paper = {n: auto_weight(statistics[n].mean, statistics[n].std) for n in auto}
    if weighting == "paper" or not auto:
        return {n: out[n] if n in out else paper[n] for n in weights}
    flat = [n for n in auto if not statistics[n].grad_norm > 0]
    if flat:
        raise ValueError(f"gradient weighting: loss {flat[0]} has no gradient on the trainable part at the start")
    target = float(np.mean([paper[n] * statistics[n].grad_norm for n in auto]))
    return {n: out[n] if n in out else target / statistics[n].grad_norm for n in weights}


def evaluate_losses(backbone, pairs, cache, opts, weights) -> dict[str, float]:
    """Mean validation losses, on subsets drawn with the training seed (the same at every
    validation, and the same population as training's random subsets)."""
    sums = {n: 0.0 for n in weights}
    count = 0
    generator = torch.Generator().manual_seed(opts.seed)
    with torch.no_grad():
        for batch in batches(pairs, opts.batch_size):
            for n, v in batch_losses(backbone, batch, cache, opts, set(weights), generator).items():
                sums[n] += float(v) * len(batch)
            count += len(batch)
    means = {n: s / max(count, 1) for n, s in sums.items()}
    means["total"] = sum(weights[n] * means[n] for n in weights)
    return means


@torch.no_grad()
def matching_quality(backbone: Backbone, pairs: list[Pair], cache: TargetCache, max_keypoints: int,
                     threshold: float = 3.0) -> dict[str, float]:
    """How well the current network matches the validation targets to their references.

    matches:   correct mutual nearest neighbours per pair, between the target's detected
               features (top `max_keypoints`, as at test time) and every reference keypoint;
               correct = the reference keypoint has a correspondence whose true target
               position is within `threshold` pixels. What localization's 2D–3D matches are.
    precision: correct / mutual matches onto reference keypoints with a correspondence.
    accuracy:  descriptor only: the target descriptor at the true position has its nearest
               reference keypoint within `threshold` pixels of the right one.
    cosine:    mean pairwise cosine of those target descriptors: the collapse indicator
               (it rises towards 1 when the descriptors drift together).
    """
    correct = mutual_with_truth = right = total = 0
    cosines = []
    by_target = {}
    for p in pairs:
        by_target.setdefault(p.target, []).append(p)
    for target, group in by_target.items():
        d = backbone.head(cache.trunks[target])
        det_xy, _ = backbone.detect(d, max_keypoints)[0]
        det_desc, _ = backbone.sample(d, det_xy)
        for p in group:
            matches0, _ = mutual_nearest_neighbours(det_desc, p.ref_desc)  # the test-time matcher
            t = torch.nonzero(matches0 >= 0).reshape(-1)
            r = matches0[t]
            expected = torch.full((len(p.ref_desc), 2), math.nan, device=det_xy.device, dtype=det_xy.dtype)
            expected[p.src_index] = p.tgt_xy.to(det_xy.dtype)
            has_truth = torch.isfinite(expected[r, 0])
            err = (det_xy[t] - expected[r]).norm(dim=1)
            correct += int((has_truth & (err <= threshold)).sum())
            mutual_with_truth += int(has_truth.sum())
            tgt_desc, _ = backbone.sample(d, p.tgt_xy)
            nn = row_max(tgt_desc @ p.ref_desc.T)[1]
            right += int(((p.ref_xy[nn] - p.ref_xy[p.src_index]).norm(dim=1) <= threshold).sum())
            total += len(tgt_desc)
            n = len(tgt_desc)
            if n > 1:
                s = tgt_desc.sum(0)
                cosines.append(float(((s * s).sum() - n) / (n * (n - 1))))
    return dict(matches=correct / max(len(pairs), 1), precision=correct / max(mutual_with_truth, 1),
                accuracy=right / max(total, 1), cosine=float(np.mean(cosines)) if cosines else math.nan)


def save_trainable(path: Path, backbone_name: str, state: dict, meta: dict) -> None:
    """A checkpoint: the trainable part's state dict and `meta` (plain values only, so
    that it loads with weights_only=True), written through a temporary name."""
    from .provenance import made_with

    with atomic_write(path) as tmp:
        torch.save({"backbone": backbone_name, "state_dict": state, "made_with": made_with(), **meta}, tmp)


def trainable_state(backbone: Backbone) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in backbone.trainable_module().state_dict().items()}


def load_trainable(backbone: Backbone, path: Path) -> dict:
    """Load an adapted trainable part into `backbone`; returns the checkpoint's metadata.
    Never unpickles code (weights_only): our checkpoints hold tensors and plain values."""
    ckpt = load_checkpoint(path, keys=("backbone", "state_dict"), map_location=backbone.device)
    if ckpt["backbone"] != backbone.name:
        raise CheckpointFileError(f"{path}: a {ckpt['backbone']} checkpoint cannot be loaded into {backbone.name}")
    try:
        backbone.trainable_module().load_state_dict(ckpt["state_dict"])
    except RuntimeError as error:  # another trainable part (e.g. xfeat.trainable changed since)
        raise CheckpointFileError(f"{path}: its weights do not fit the {backbone.name} part being adapted "
                                  f"({' '.join(str(error).split())[:300]}); {REBUILD}") from None
    return {k: v for k, v in ckpt.items() if k != "state_dict"}


QUALITY_COLUMNS = ["matches", "precision", "accuracy", "cosine"]
LOG_COLUMNS = ["step", "split", *LOSSES, "total", *QUALITY_COLUMNS, "wall_time_s"]


def train(backbone: Backbone, train_pairs: list[Pair], val_pairs: list[Pair], cache: TargetCache,
          weights: dict[str, float], opts: TrainingOptions, model_path: Path, log_path: Path,
          provenance: dict | None = None) -> Path:
    """Adapt `backbone.trainable_module()`; writes the best checkpoint by `opts.select_by`
    (with `provenance`, the resolved weights and options that made it) and the log."""
    if not train_pairs:
        raise TrainingError("no training pairs: no kept training image has covisible reference images")
    if not val_pairs:
        raise TrainingError("no validation pairs: no kept validation image has covisible reference images, so no "
                            "checkpoint can be chosen; add validation images (split.n_val) or check the registration log")
    torch.manual_seed(opts.seed)
    generator = torch.Generator().manual_seed(opts.seed)
    rng = np.random.default_rng(opts.seed)
    optimizer = torch.optim.Adam(backbone.trainable_parameters(), lr=opts.lr)
    rows, start = [], time.perf_counter()
    model_path, log_path = Path(model_path), Path(log_path)
    meta = dict(weights=weights, options=asdict(opts), **(provenance or {}))

    def validate(step):
        v = evaluate_losses(backbone, val_pairs, cache, opts, weights)
        v |= matching_quality(backbone, val_pairs, cache, opts.max_keypoints, opts.match_threshold)
        rows.append({"step": step, "split": "val", **v, "wall_time_s": time.perf_counter() - start})
        logger.info("step %d: val loss %.5f, %.1f correct matches per pair (precision %.3f), descriptor accuracy %.3f, "
                    "cosine %.3f", step, v["total"], v["matches"], v["precision"], v["accuracy"], v["cosine"])
        return v, (v["matches"] if opts.select_by == "matches" else -v["total"])

    v, best = validate(0)
    best_step, best_state, best_values, since, epoch = 0, trainable_state(backbone), v, 0, []

    def keep_best(path):
        save_trainable(path, backbone.name, best_state, dict(meta, step=best_step, val_loss=best_values["total"],
                                                              val_matches=best_values["matches"]))

    for step in tqdm(range(1, opts.steps + 1), desc="training", unit="step"):
        if not epoch:
            epoch = batches(train_pairs, opts.batch_size, rng)
        batch = epoch.pop()
        losses = batch_losses(backbone, batch, cache, opts, set(weights), generator)
        total = sum(weights[n] * losses[n] for n in weights)
        bad = [n for n, v in {**losses, "total": total}.items() if not torch.isfinite(v)]
        if bad:
            # Snakemake deletes a failed job's outputs: keep the best checkpoint so far beside them.
            kept = model_path.with_name("last_good.pt")
            keep_best(kept)
            write_log(rows, log_path.with_name("last_good_training_log.csv"))
            raise TrainingError(f"non-finite loss {', '.join(bad)} at step {step}; the checkpoint of step {best_step} is kept in {kept}")
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        rows.append({"step": step, "split": "train", **{n: float(v.detach()) for n, v in losses.items()}, "total": float(total.detach()),
                     "wall_time_s": time.perf_counter() - start})
        if step % opts.val_every == 0 or step == opts.steps:
            v, score = validate(step)
            since += 1
            if score > best:
                best, best_step, best_state, best_values, since = score, step, trainable_state(backbone), v, 0
            if opts.patience and since >= opts.patience:
                logger.info("no better %s for %d validations: stopping at step %d", opts.select_by, since, step)
                break
    keep_best(model_path)
    write_log(rows, log_path)
    logger.info("kept step %d of %d by %s (step 0 = the starting network): val loss %.5f, %.1f correct matches per pair",
                best_step, opts.steps, opts.select_by, best_values["total"], best_values["matches"])
    return model_path


def write_log(rows: list[dict], path: Path) -> None:
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, LOG_COLUMNS, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else v) for k, v in r.items()})
