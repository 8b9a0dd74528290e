"""The adaptation stages' work: the loss statistics under the starting network, the
training of one method for one target condition, and one update of an online stream,
from the files earlier stages wrote."""
from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pandas as pd

from . import logger
from .backbones import build_backbone
from .correspondences import not_adapted_reason, read_correspondences
from .datasets import load_dataset
from .io.files import atomic_write
from .losses import LOSSES
from .methods import MethodSpec
from .splits import read_split
from .sweeps import shot_subset
from .training import (LossOptions, LossStatistics, TargetCache, TrainingOptions, load_pairs, loss_statistics,
                       resolve_weights, train, write_log)

# The training options the losses read (LossOptions' fields).
LOSS_OPTION_KEYS = {f.name for f in fields(LossOptions)} - {"max_keypoints"}


def _prepare(dataset: dict, backbone_name: str, backbone_options: dict, device: str, correspondences: Path, features: Path,
             training: dict, split: Path | None):
    ds = load_dataset(**dataset)
    backbone = build_backbone(backbone_name, backbone_options, device)
    pairs = read_correspondences(correspondences)
    if training.get("shots"):
        pairs = few_shot_pairs(pairs, split, training["shots"], training["shots_seed"])
    cache = TargetCache(backbone, ds.image_root, [p.target for p in pairs])
    train_pairs = load_pairs([p for p in pairs if p.split == "train"], features, cache, backbone.device)
    val_pairs = load_pairs([p for p in pairs if p.split == "val"], features, cache, backbone.device)
    logger.info("%d training and %d validation pairs from %s", len(train_pairs), len(val_pairs), correspondences)
    return backbone, cache, train_pairs, val_pairs


def few_shot_pairs(pairs: list, split: Path | None, shots: int, seed: int) -> list:
    """The pairs whose target is among the first `shots` of each condition's seeded order
    of training images (kept by registration or not: a shot that fails to register is
    lost, as in the full run); validation pairs stay."""
    if split is None:
        raise ValueError("a method with `shots` needs the split (results/{dataset}/splits.csv)")
    table = read_split(split)
    train = table[table.split == "train"]
    chosen = {n for c in dict.fromkeys(train.condition) for n in shot_subset(train[train.condition == c].name.tolist(), shots, seed)}
    kept = [p for p in pairs if p.split != "train" or p.target in chosen]
    logger.info("%d shots: %d of %d kept training images", shots,
                len({p.target for p in kept if p.split == "train"}), len({p.target for p in pairs if p.split == "train"}))
    return kept


def measure_statistics(*, dataset: dict, backbone: str, backbone_options: dict, options: dict, device: str,
                       correspondences: Path, features: Path, split: Path | None, output: Path) -> Path:
    """Every loss's mean, std and gradient norm under the starting network (`output`, CSV;
    empty for a condition that is not adapted: nothing to measure them on)."""
    if reason := not_adapted_reason(correspondences):
        logger.warning("no loss statistics: %s", reason)
        return write_statistics({}, output)
    net, cache, train_pairs, _ = _prepare(dataset, backbone, backbone_options, device, correspondences, features, options, split)
    stats = loss_statistics(net, train_pairs, cache, LossOptions.from_options(options, backbone_options["max_keypoints"]))
    for name, s in stats.items():
        logger.info("%-9s mean %.5f std %.5f gradient norm %.4g", name, s.mean, s.std, s.grad_norm)
    return write_statistics(stats, output)


STATISTICS_COLUMNS = ["loss", "mean", "std", "grad_norm"]


def write_statistics(stats: dict[str, LossStatistics], path: Path) -> Path:
    rows = [dict(loss=n, mean=s.mean, std=s.std, grad_norm=s.grad_norm) for n, s in stats.items()]
    with atomic_write(path) as tmp:
        pd.DataFrame(rows, columns=STATISTICS_COLUMNS).to_csv(tmp, index=False)
    return Path(path)


def read_statistics(path: Path) -> dict[str, LossStatistics]:
    """The loss statistics of `path`; none ({}) for a condition that is not adapted (its
    file has no row: nothing to measure them on)."""
    df = pd.read_csv(path)
    if list(df.columns) == STATISTICS_COLUMNS and df.empty:
        return {}
    if list(df.columns) != STATISTICS_COLUMNS or set(LOSSES) - set(df.loss):
        raise ValueError(f"{path}: expected columns {STATISTICS_COLUMNS} and a row per loss {list(LOSSES)}; "
                         "it was written by another version: delete it, it will be rebuilt")
    return {r.loss: LossStatistics(float(r.mean), float(r.std), float(r.grad_norm)) for r in df.itertuples()}


def train_method(*, dataset: dict, backbone: str, backbone_options: dict, method: MethodSpec, device: str,
                 correspondences: Path, features: Path, statistics: Path | None, split: Path | None, model: Path,
                 log: Path) -> Path:
    """Train one method for one condition; `statistics` is read when its weights are 'auto'.
    The checkpoint records the resolved weights and options (see training.train). A
    condition that is not adapted (too few registered images) gets the starting network,
    its checkpoint saying why (`trained: false`, `reason`)."""
    if reason := not_adapted_reason(correspondences):
        return keep_start(dataset, backbone, backbone_options, device, method.name, reason, model, log)
    training = method.training
    weighting = training["weighting"]
    lambdas = resolve_weights(method.weights, read_statistics(statistics) if statistics else None, weighting)
    logger.info("%s: loss weights (%s weighting): %s", method.name, weighting, ", ".join(f"{n} = {w:.4g}" for n, w in lambdas.items()))
    net, cache, train_pairs, val_pairs = _prepare(dataset, backbone, backbone_options, device, correspondences, features, training, split)
    opts = TrainingOptions.from_options(training, backbone_options["max_keypoints"])
    logger.info("options: %s", opts)
    provenance = dict(configured_weights=dict(method.weights), weighting=weighting, backbone_options=dict(backbone_options),
                      correspondences=str(correspondences), shots=method.shots)
    return train(net, train_pairs, val_pairs, cache, lambdas, opts, model, log, provenance)


def keep_start(dataset: dict, backbone: str, backbone_options: dict, device: str, method: str, reason: str, model: Path,
               log: Path) -> Path:
    """The starting network saved as `method`'s model, saying why it was not trained."""
    from .training import save_trainable, trainable_state

    logger.warning("%s keeps the starting network: %s", method, reason)
    net = build_backbone(backbone, backbone_options, device)
    save_trainable(model, net.name, trainable_state(net), dict(method=method, trained=False, reason=reason, step=0))
    write_log([], log)
    return Path(model)


def replay_repeats(accepted: int, replayed: int, share: float | None) -> int:
    """How many times each replayed few-shot training pair enters an online update's epoch
    so that the few-shot pairs make about `share` of it beside `accepted` pseudo-labelled
    pairs: round(share / (1 − share) · accepted / replayed), at least once (None, or no
    pair of either kind: once). Uniform replay lets the accepted queries, ten times the
    few-shot images after four rounds, outweigh the only labels registered independently."""
    if share is None or not accepted or not replayed:
        return 1
    if not 0 < share < 1:
        raise ValueError(f"online.fewshot_share must lie strictly between 0 and 1, got {share}")
    return max(1, round(share / (1 - share) * accepted / replayed))


def train_round(*, dataset: dict, backbone: str, backbone_options: dict, method: MethodSpec, device: str, seed: int,
                steps: int, accept: str, previous: Path | None, rounds: list[Path], fewshot: Path | None,
                fewshot_shots: tuple[int, int] | None, split: Path | None, statistics: Path | None, features: Path,
                model: Path, log: Path, fewshot_share: float | None, followed: tuple[str, bool] | None = None,
                keep: str = "matches", judge=None) -> Path:
    """One online update (adaptloc.online): train on from the `previous` checkpoint (None:
    the starting network) on every accepted image of `rounds` (their pseudo-label
    correspondences; the last is this round's) and the `fewshot` correspondences (those of
    the start method's own shots, `fewshot_shots` = (shots, seed), where it trained on
    fewer), for `steps` steps at `seed`, with `method`'s losses and options; the checkpoint
    is the step of most correct validation matches (step 0: the previous network).
    `fewshot_share`: the few-shot training pairs are repeated so that they make about that
    share of every epoch (`replay_repeats`; None: every pair once). `followed`: (stream,
    whether its update of this round trained), for the control that follows it: it
    updates in the rounds that stream updates. `keep`: the rule that keeps the trained
    checkpoint or rolls back to the previous network (adaptloc.keep; `judge`, an
    adaptloc.keep.Judge, for a rule that localizes the validation images).

    The weights are `method`'s: numbers as given; 'auto' from its loss `statistics` (a
    stream from a few-shot method), or, for a stream with no labelled image (or whose start
    is not adapted on this condition: its statistics are empty), measured once at its first
    update under the starting network and carried by its checkpoints. A round
    that added no labelled image trains nothing (the control stream, `accept: none`,
    trains on the few-shot images alone in every round, or in the rounds of the stream it
    follows); nor does an update without training or validation images. Then the previous
    network is re-saved, saying why."""
    from .methods import needs_statistics
    from .training import load_trainable, save_trainable, trainable_state

    ds = load_dataset(**dataset)
    net = build_backbone(backbone, backbone_options, device)
    meta = load_trainable(net, previous) if previous else {}
    per_round = [read_correspondences(path) for path in rounds]  # each file read once
    this_round = per_round[-1] if per_round else []
    accepted = [p for found in per_round for p in found]
    replayed = []
    if fewshot:
        own = read_correspondences(fewshot)
        replayed = few_shot_pairs(own, split, *fewshot_shots) if fewshot_shots else own
    pairs = accepted + replayed
    training = dict(method.training, seed=seed, steps=steps, select_by="matches")
    train_targets = {p.target for p in pairs if p.split == "train"}
    val_targets = {p.target for p in pairs if p.split == "val"}
    provenance = dict(method=method.name, previous=str(previous) if previous else None, rounds=[str(r) for r in rounds],
                      fewshot=str(fewshot) if fewshot else None, train_images=len(train_targets),
                      val_images=len(val_targets), backbone_options=dict(backbone_options), accept=accept,
                      fewshot_share=fewshot_share)
    why = None
    if accept != "none" and not {p.target for p in this_round}:
        why = "this round added no labelled image"
    elif accept == "none" and followed is not None and not followed[1]:
        why = f"{followed[0]}, which this control follows, did not update this round"
    elif not train_targets or not val_targets:
        why = "no accepted image to train on yet" if not train_targets else "no validation image yet"
    if why:
        logger.warning("online update: %s; the previous network is kept", why)
        save_trainable(model, net.name, trainable_state(net), dict(provenance, trained=False, reason=why, step=0,
                                                                    weights=meta.get("weights")))
        write_log([], log)
        return Path(model)
    cache = TargetCache(net, ds.image_root, sorted(train_targets | val_targets))
    accepted_train = load_pairs([p for p in accepted if p.split == "train"], features, cache, net.device)
    replayed_train = load_pairs([p for p in replayed if p.split == "train"], features, cache, net.device)
    repeats = replay_repeats(len(accepted_train), len(replayed_train), fewshot_share)
    train_pairs = accepted_train + replayed_train * repeats
    val_pairs = load_pairs([p for p in pairs if p.split == "val"], features, cache, net.device)
    logger.info("online update: %d training pairs of %d images (%d accepted, %d few-shot ×%d), %d validation pairs of "
                "%d images", len(train_pairs), len(train_targets), len(accepted_train), len(replayed_train), repeats,
                len(val_pairs), len(val_targets))
    measured = read_statistics(statistics) if statistics else {}  # {}: a start not adapted on this condition
    if not needs_statistics(method.weights):
        lambdas = resolve_weights(method.weights, None, training["weighting"])
    elif measured:
        lambdas = resolve_weights(method.weights, measured, training["weighting"])
    elif "rounds" in meta and meta.get("weights"):  # an earlier update of this stream measured them
        lambdas = meta["weights"]
    else:
        stats = loss_statistics(net, train_pairs, cache, LossOptions.from_options(
            {k: v for k, v in training.items() if k in LOSS_OPTION_KEYS}, backbone_options["max_keypoints"]))
        lambdas = resolve_weights(method.weights, stats, training["weighting"])
    logger.info("%s's loss weights: %s", method.name, ", ".join(f"{n} = {w:.4g}" for n, w in lambdas.items()))
    opts = TrainingOptions.from_options(training, backbone_options["max_keypoints"])
    previous_state = trainable_state(net) if keep != "matches" else None  # what a roll-back returns to
    path = train(net, train_pairs, val_pairs, cache, lambdas, opts, model, log, dict(provenance, trained=True, keep=keep))
    if keep == "matches":
        return path
    return keep_or_roll_back(net, previous_state, ds, sorted(val_targets), keep, judge, [fewshot, *rounds] if fewshot else rounds,
                             backbone_options["max_keypoints"], path)


def keep_or_roll_back(net, previous_state: dict, ds, names: list[str], keep: str, judge, labelled: list[Path],
                      max_keypoints: int, model: Path) -> Path:
    """The keep rule on an update's checkpoint `model` (adaptloc.keep): re-saved as it
    is, or as the previous network, with both networks' scores on the validation `names`
    (their labels from the `labelled` correspondences files, or their true poses)."""
    from .correspondences import read_target_poses
    from .keep import KEEP_RULES, judge_update
    from .training import load_trainable, save_trainable, trainable_state

    if keep not in KEEP_RULES:
        raise ValueError(f"keep must be one of {KEEP_RULES}, got {keep!r}")
    if judge is None:
        raise ValueError(f"keep: {keep} localizes the validation images: give it the map, pairs and options (a Judge)")
    meta = {k: v for k, v in load_trainable(net, model).items() if k not in ("backbone", "made_with")}
    if meta["step"] == 0:  # the update kept the previous network already
        return Path(model)
    if keep == "ground_truth":
        reference = {n: ds.view(n).pose for n in names}
        missing = [n for n, p in reference.items() if p is None]
        if missing:
            raise ValueError(f"{ds.name}: keep: ground_truth needs the true pose of every validation image; "
                             f"{', '.join(missing[:5])} have none: use keep: localization")
    else:
        reference = {}
        for path in labelled:
            reference |= read_target_poses(path, split="val")
        reference = {n: reference[n] for n in names}
    kept, scores = judge_update(net, previous_state, trainable_state(net), ds, names, reference, judge, max_keypoints)
    if not kept:
        meta |= dict(step=0, rolled_back_step=meta["step"], reason=f"rolled back by keep: {keep}")
    save_trainable(model, net.name, trainable_state(net), dict(meta, kept=kept, keep_scores=scores))
    return Path(model)
