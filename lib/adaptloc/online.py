"""Online adaptation from the query stream.

A target condition's test queries arrive in a fixed seeded order, cut into `rounds`.
Round r localizes its queries with the network kept after round r − 1 (round 1: the
stream's starting method), so each query is scored with the pose it got on arrival, from
a network that never trained on it. A localized query becomes a pseudo-labelled training
image if it passes the acceptance rule, which reads no ground truth:

1. at least `min_inliers` PnP inliers (the registration's threshold), and
2. split-half agreement: the query's keypoints are split at random into two halves, each
   keypoint with all its 2D–3D correspondences (so the halves share no keypoint), and
   each half is solved on its own; each must give a pose with at least
   `half_min_inliers` inliers, the two must agree within `agreement` (m, °), and the
   accepted pose (from all correspondences) must agree with both. The halves are
   independent estimates: a pose carried by a small coincidental consensus (the usual
   failure at night) is not found again by both halves, while a pose that the matches
   support throughout is. It needs no second feature type, so it serves the stream that
   starts with no labelled image and no SIFT model as well as the few-shot one.

A stream's `accept` says which queries it accepts: `rule` (the rule above), `none` (the
control: no query, so each update trains on the replayed few-shot images alone, with the
same steps, which tells what the pseudo-labels add from what the extra steps do) or `all`
(every query with its true pose: the transductive ceiling, never a method). A stream that
`follows` another takes that stream's decisions round by round, so that a comparison of
the two differs in one thing: the oracle accepts the queries `online` accepted (its own
network localizes them on arrival, but which queries train is `online`'s, so "what the
labels cost" compares one accepted set), and the control updates in the rounds `online`
updates (a round in which `online` accepts nothing trains neither).

Its correspondences come from reprojecting the map with its estimated pose (or, for the
oracle, its ground-truth pose), with the few-shot images' occlusion and view tests
(adaptloc.correspondences). After each round the network trains on from its previous
state on every image accepted so far (replay), plus the few-shot images when the stream
starts from a few-shot method (those of its own shots, repeated to make `fewshot_share`
of every epoch); a round that accepts nothing
trains nothing (the control stream excepted). The checkpoint is chosen by correct
validation matches with the previous network as step 0 (adaptloc.training), whatever the
method's own `select_by`, so an update that makes the matching metric worse is not kept. Validation images are the few-shot ones, or, for a
stream with no labelled image, a seeded `pseudo_validation` share of the accepted images
that is never trained on (a label-free checkpoint rule: pseudo-labels judge the update).
A stream's `keep` rule may then roll the update back by how it localizes those validation
images (adaptloc.keep).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import logger
from .geometry import Pose, pose_errors
from .localization import MapIndex, correspondences_2d3d
from .splits import name_rank

ACCEPT_COLUMNS = ["name", "condition", "round", "localized", "num_inliers", "half_inliers_a", "half_inliers_b",
                  "half_dt_m", "half_dr_deg", "full_dt_m", "full_dr_deg", "accepted", "role", "reason", "error_m", "error_deg"]
ACCEPT_MODES = ("rule", "none", "all")


class StreamError(ValueError):
    pass


@dataclass(frozen=True)
class Stream:
    """One stream as the rules resolve it from `online.streams` (a name per training seed)."""

    name: str
    start: str  # the method whose network round 1 localizes with
    start_trained: bool
    method: str  # the trained method whose losses and options each update uses
    seed: int  # training seed of every update
    labels: str  # estimated | ground_truth (the oracle)
    accept: str = "rule"  # rule | none (the control) | all (the transductive ceiling)
    follows: str | None = None  # the stream (at this seed) whose accepted queries, round by round, this one takes
    keep: str = "matches"  # the rule that keeps an update or rolls back (adaptloc.keep)

    @property
    def needs_ground_truth(self) -> bool:
        return self.labels == "ground_truth"

    @property
    def validation(self) -> str:
        """fewshot: the start method's validation images; pseudo: held-out accepted images."""
        return "fewshot" if self.start_trained else "pseudo"


def stream_order(names: list[str], condition: str, seed: int) -> list[str]:
    """The order in which a condition's test queries arrive: seeded, keyed by name."""
    return sorted(names, key=lambda n: name_rank(n, f"stream/{condition}", seed))


def rounds_of(names: list[str], rounds: int) -> list[list[str]]:
    """`names` cut into `rounds` consecutive chunks of (nearly) equal size."""
    if rounds < 1:
        raise StreamError(f"online.rounds must be at least 1, got {rounds}")
    if rounds > len(names):
        raise StreamError(f"online.rounds = {rounds} exceeds the {len(names)} queries of the stream; lower online.rounds")
    return [list(c) for c in np.array_split(np.array(names, dtype=object), rounds)]


def stream_queries(split: pd.DataFrame, condition: str, rounds: int, seed: int, order: list[str] | None) -> list[list[str]]:
    """Each round's queries of `condition`: its test queries in stream order (`order`: a
    given list of names, which must be exactly those test queries)."""
    tests = split[(split.condition == condition) & (split.split == "test")].name.tolist()
    if order is None:
        return rounds_of(stream_order(tests, condition, seed), rounds)
    mine = [n for n in order if n in set(split[split.condition == condition].name)]
    unknown = sorted(set(mine) - set(tests))
    missing = sorted(set(tests) - set(mine))
    if unknown or missing or len(mine) != len(set(mine)):
        raise StreamError(f"the online.order file lists images that are not {condition} test queries of the split "
                          f"({', '.join(unknown[:5]) or 'none'}), leaves out test queries ({', '.join(missing[:5]) or 'none'})"
                          f" or repeats names; list each {condition} test query of splits.csv once")
    return rounds_of(mine, rounds)


def read_order(path: str | None) -> list[str] | None:
    if path is None:
        return None
    if not Path(path).is_file():
        raise StreamError(f"online.order: {path} does not exist; give a file with one query name per line, or leave the "
                          "dataset out of online.order (the seeded order)")
    return [line.strip() for line in Path(path).read_text().splitlines() if line.strip() and not line.startswith("#")]


def check_order_names(order: list[str], known: set[str], path: str) -> None:
    """Before any job runs: every name of a given stream order must be a query of the dataset."""
    unknown = [n for n in order if n not in known]
    if unknown:
        raise StreamError(f"{path}: {len(unknown)} names are no query of the dataset ({', '.join(unknown[:5])}); "
                          "list test queries by their image names (as in splits.csv)")


def round_names(split: pd.DataFrame, conditions: list[str], rounds: int, seed: int, order: list[str] | None,
                batch: str) -> dict[str, list[str]]:
    """Queries per condition of one batch: 'round{r}' of every target condition's stream,
    or 'after': every test query (all conditions), re-localized with the final networks."""
    if batch == "after":
        rows = split[split.split == "test"]
        return {c: rows[rows.condition == c].name.tolist() for c in dict.fromkeys(rows.condition)}
    r = int(batch.removeprefix("round"))
    return {c: stream_queries(split, c, rounds, seed, order)[r - 1] for c in conditions}


# Acceptance ----------------------------------------------------------------------------------

def split_halves(kp_idx: np.ndarray, seed: int) -> list[np.ndarray]:
    """Indices of the 2D–3D correspondences in two halves that share no query keypoint: the
    distinct keypoints are split at random, each with all of its correspondences."""
    keypoints = np.unique(kp_idx)
    rng = np.random.default_rng(seed)
    first = set(rng.permutation(keypoints)[: (len(keypoints) + 1) // 2].tolist())
    in_first = np.array([k in first for k in kp_idx.tolist()], bool)
    return [np.flatnonzero(in_first), np.flatnonzero(~in_first)]


def split_half_poses(camera, keypoints: np.ndarray, kp_idx: np.ndarray, pids: np.ndarray, index: MapIndex,
                     ransac_max_error: float, seed: int):
    """Two poses, each from one half of the 2D–3D correspondences (`split_halves`)."""
    from .localization import PoseEstimate, estimate_pose_from

    halves = split_halves(kp_idx, seed)
    out = []
    for h in halves:
        if len(h) < 4:
            out.append(PoseEstimate(None, 0, len(h), kp_idx[h], pids[h], np.zeros(len(h), bool)))
        else:
            out.append(estimate_pose_from(camera, keypoints, kp_idx[h], pids[h], index, ransac_max_error))
    return out


@dataclass
class Acceptance:
    name: str
    condition: str
    round: int
    localized: bool
    num_inliers: int
    half_inliers_a: int
    half_inliers_b: int
    half_dt_m: float
    half_dr_deg: float
    full_dt_m: float  # the accepted pose against the farther of the two halves
    full_dr_deg: float
    accepted: bool
    role: str  # train | val (pseudo-validation) | '' (not accepted)
    reason: str
    error_m: float = math.nan  # against ground truth, for the log only (never read by the rule)
    error_deg: float = math.nan


def accept(camera, pose: Pose | None, keypoints: np.ndarray, matches: dict[str, np.ndarray], index: MapIndex, *,
           min_inliers: int, half_min_inliers: int, num_inliers: int, agreement: tuple[float, float],
           ransac_max_error: float, seed: int) -> tuple[bool, str, tuple[int, int, float, float, float, float]]:
    """The acceptance rule for one localized query: (accepted, reason, the halves' inliers,
    their disagreement and the accepted pose's disagreement with the farther half)."""
    nan = math.nan
    if pose is None:
        return False, "not localized", (0, 0, nan, nan, nan, nan)
    if num_inliers < min_inliers:
        return False, f"{num_inliers} inliers < {min_inliers}", (0, 0, nan, nan, nan, nan)
    kp_idx, pids = correspondences_2d3d(matches, index)
    a, b = split_half_poses(camera, keypoints, kp_idx, pids, index, ransac_max_error, seed)
    if a.pose is None or b.pose is None:
        return False, "a half of the correspondences gives no pose", (a.num_inliers, b.num_inliers, nan, nan, nan, nan)
    dt, dr = pose_errors(a.pose, b.pose)
    (ta, ra), (tb, rb) = pose_errors(pose, a.pose), pose_errors(pose, b.pose)
    numbers = (a.num_inliers, b.num_inliers, float(dt), float(dr), float(max(ta, tb)), float(max(ra, rb)))
    if min(a.num_inliers, b.num_inliers) < half_min_inliers:
        return False, f"a half has {min(a.num_inliers, b.num_inliers)} inliers < {half_min_inliers}", numbers
    if dt > agreement[0] or dr > agreement[1]:
        return False, f"half poses disagree by {dt:.2f} m, {dr:.2f}°", numbers
    if numbers[4] > agreement[0] or numbers[5] > agreement[1]:
        return False, f"the pose disagrees with a half by {numbers[4]:.2f} m, {numbers[5]:.2f}°", numbers
    return True, "", numbers


def pseudo_role(name: str, fraction: float, seed: int) -> str:
    """An accepted image's role for a stream without labelled images: a fixed seeded share
    `fraction` validates (never trains), the rest trains; keyed by name, so an image keeps
    its role in every round."""
    u = int(name_rank(name, "pseudo-validation", seed)[:8], 16) / 16**8
    return "val" if u < fraction else "train"


def accept_round(dataset, names: list[str], condition: str, round_: int, pairs: dict[str, list[str]], features: Path,
                 matches: Path, poses: Path, log: Path, model: Path, *, min_inliers: int, half_min_inliers: int,
                 agreement: tuple[float, float], ransac_max_error: float, pseudo_validation: float, seed: int,
                 mode: str = "rule", followed: tuple[str, set[str]] | None = None) -> list[Acceptance]:
    """The acceptance rule applied to one round's queries of `condition` (`mode`: the
    stream's `accept`; the rule's numbers are logged whatever it is). `agreement` is in
    metres and degrees, its metres read in the dataset's units (`units_per_metre`: a model
    not in metres, adaptloc.scale), as the map's poses are. `followed`: (stream, the names
    it accepted this round): a stream of the rule that follows another accepts those."""
    if mode not in ACCEPT_MODES:
        raise StreamError(f"accept must be one of {ACCEPT_MODES}, got {mode!r}")
    import pycolmap
    from tqdm import tqdm

    from .io.h5 import open_h5, read_features, read_matches
    from .io.poses import read_poses

    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model)), dataset.units_per_metre)
    agreement = (agreement[0] * dataset.units_per_metre, agreement[1])
    estimates = read_poses(poses)
    truth_known = dataset.has_ground_truth(condition)
    out = []
    with open_h5(features) as ff, open_h5(matches) as fm, open_h5(log) as fl:
        for name in tqdm(names, desc=f"acceptance ({condition}, round {round_})", unit="query"):
            view = dataset.view(name)
            pose = estimates.get(dataset.submission_name(name))
            localized = bool(fl[name]["localized"][()])
            num_inliers = int(fl[name]["num_inliers"][()])
            matches_by_ref = {r: read_matches(fm, name, r)[0] for r in pairs.get(name, [])}
            ok, reason, numbers = accept(
                view.camera, pose if localized else None, read_features(ff, name).keypoints, matches_by_ref, index,
                min_inliers=min_inliers, half_min_inliers=half_min_inliers, num_inliers=num_inliers, agreement=agreement,
                ransac_max_error=ransac_max_error,
                seed=int(name_rank(name, "halves", seed)[:7], 16))  # < 2^31: pycolmap's RANSAC seed is an int
            if mode == "none":
                ok, reason = False, "control stream: no query is accepted"
            elif mode == "all":
                ok, reason = True, "ceiling stream: every query is accepted"
            elif followed is not None:
                ok = name in followed[1]
                reason = f"{'accepted' if ok else 'not accepted'} by {followed[0]} (followed)"
            a = Acceptance(name, condition, round_, localized, num_inliers, *numbers, ok,
                           pseudo_role(name, pseudo_validation, seed) if ok else "", reason)
            if truth_known and pose is not None and view.pose is not None:
                a.error_m, a.error_deg = map(float, pose_errors(pose, view.pose))
            out.append(a)
    log_acceptance(out, condition, round_)
    return out


RIGHT = (0.5, 5.0)  # what an accepted image must be within to count as right in the log


def log_acceptance(rows: list[Acceptance], condition: str, round_: int) -> None:
    accepted = [r for r in rows if r.accepted]
    known = [r for r in accepted if math.isfinite(r.error_m)]
    right = sum(r.error_m <= RIGHT[0] and r.error_deg <= RIGHT[1] for r in known)
    msg = f"{condition} round {round_}: {sum(r.localized for r in rows)} of {len(rows)} localized, {len(accepted)} accepted"
    if known:
        msg += f" (ground truth, for this log only: {right} right, {len(known) - right} wrong within {RIGHT[0]:g} m, {RIGHT[1]:g}°)"
    logger.info(msg)
    if not accepted:
        logger.warning("%s round %d: no query accepted; the next round keeps the network", condition, round_)


def write_acceptance(rows: list[Acceptance], path: Path) -> Path:
    from .io.files import atomic_write

    with atomic_write(path) as tmp:
        pd.DataFrame([asdict(r) for r in rows], columns=ACCEPT_COLUMNS).to_csv(tmp, index=False, float_format="%.6g")
    return Path(path)


def read_acceptance(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path, keep_default_na=False, na_values=[""])
    if list(df.columns) != ACCEPT_COLUMNS:
        raise StreamError(f"{path}: expected columns {ACCEPT_COLUMNS}; it was written by another version: delete it")
    df["role"] = df.role.fillna("")
    df["reason"] = df.reason.fillna("")
    return df


def label_targets(dataset, rows: list[Acceptance], poses: Path, labels: str) -> list[tuple[str, str, object, Pose]]:
    """(name, role, camera, pose) of the accepted images: the estimated pose, or with
    `labels` = ground_truth (the oracle) the true one."""
    from .io.poses import read_poses

    estimates = read_poses(poses)
    out = []
    for r in rows:
        if not r.accepted:
            continue
        view = dataset.view(r.name)
        if labels == "ground_truth":
            if view.pose is None:
                raise StreamError(f"{r.name}: the oracle stream needs ground-truth poses, which this dataset lacks")
            pose = view.pose
        else:
            pose = estimates[dataset.submission_name(r.name)]
        out.append((r.name, r.role, view.camera, pose))
    return out


# The round table -----------------------------------------------------------------------------

ROUND_COLUMNS = ["stream", "condition", "round", "queries", "localized", "accepted", "accepted_right", "accepted_wrong",
                 "update", "kept_step", "val_matches", "val_cosine", "train_images"]


def round_row(stream: str, condition: str, round_: int, acceptance: pd.DataFrame, training_log: Path,
              model_meta: dict) -> dict:
    """One row of the round table: what the round localized and accepted (right / wrong
    against ground truth where the dataset has it; the log's only use of it) and what its
    update kept."""
    acc = acceptance[acceptance.accepted]
    known = acc[np.isfinite(acc.error_m)]
    right = int(((known.error_m <= RIGHT[0]) & (known.error_deg <= RIGHT[1])).sum())
    row = dict(stream=stream, condition=condition, round=round_, queries=len(acceptance), localized=int(acceptance.localized.sum()),
               accepted=len(acc), accepted_right=right if len(known) else math.nan,
               accepted_wrong=len(known) - right if len(known) else math.nan,
               update=update_label(model_meta),
               kept_step=math.nan, val_matches=math.nan, val_cosine=math.nan, train_images=math.nan)
    row["kept_step"] = model_meta.get("step", math.nan) if model_meta.get("trained", True) else math.nan
    row["train_images"] = model_meta.get("train_images", math.nan)
    if Path(training_log).stat().st_size:
        log = pd.read_csv(training_log)
        val = log[log.split == "val"]
        if len(val) and "step" in model_meta:
            best = val[val.step == model_meta["step"]]
            if len(best):
                row["val_matches"], row["val_cosine"] = float(best.matches.iloc[0]), float(best.cosine.iloc[0])
    return row


def update_label(meta: dict) -> str:
    """What a round's update did: trained (and kept), rolled back by the keep rule (with
    both networks' validation images localized), or none and why."""
    if not meta.get("trained", True):
        return f"none: {meta.get('reason', 'network kept')}"
    if meta.get("kept", True):
        return "trained"
    s = meta["keep_scores"]
    return (f"rolled back ({meta['reason']}): step {meta['rolled_back_step']} localizes {s['update']['agreeing']} of "
            f"{s['update']['images']} validation images, the previous network {s['previous']['agreeing']}")


def resolve_streams(online: dict, methods: dict[str, dict], base_seed: int, ground_truth: bool = True,
                    dataset: str = "") -> dict[str, Stream]:
    """Every stream of `online.streams` at every seed of `online.seeds`: '{name}' at the
    backbone's own training seed, '{name}-seed{s}' at the others, starting from the
    start method's run at the same seed (a seeds-sweep method, '{start}-seed{s}'); a
    stream that `follows` another follows it at the same seed. Without `ground_truth` (a
    dataset whose target queries have no true poses) the streams that read it (the
    oracle, the ceiling) are left out, with one log line (a keep rule that reads it is
    refused where the stream's jobs are asked for: `check_keep`)."""
    from .keep import KEEP_RULES

    out = {}
    streams = online.get("streams") or {}
    for name, c in streams.items():
        follows = c.get("follows")
        if follows is not None:
            leader = streams.get(follows)
            if leader is None or follows == name:
                raise StreamError(f"online.streams.{name}.follows: {follows!r} is not another stream of online.streams "
                                  f"({', '.join(s for s in streams if s != name)})")
            if leader.get("accept", "rule") != "rule" or leader.get("follows") or leader["labels"] != "estimated":
                raise StreamError(f"online.streams.{name}.follows: {follows!r} must be a stream of the acceptance rule with "
                                  "estimated labels that follows no other (the one whose decisions are compared)")
            if c.get("accept", "rule") == "all" or leader["start"] != c["start"]:
                raise StreamError(f"online.streams.{name}: a stream that follows {follows!r} must start where it starts "
                                  f"({leader['start']!r}) and accept by rule or none (not all)")
            if c.get("accept", "rule") == "rule" and c["labels"] != "ground_truth":
                raise StreamError(f"online.streams.{name}: a stream that follows {follows!r} by its rule takes the queries "
                                  f"{follows!r} accepted, which it may not have localized itself: give it labels: "
                                  "ground_truth (the oracle) or accept: none (the control)")
        keep = c.get("keep", "matches")
        if keep not in KEEP_RULES:
            raise StreamError(f"online.streams.{name}.keep: {keep!r} is not a keep rule ({', '.join(KEEP_RULES)})")
        if follows is not None and keep != streams[follows].get("keep", "matches"):
            raise StreamError(f"online.streams.{name}: it follows {follows!r}, so it keeps or rolls back its updates by "
                              f"the same rule; give it keep: {streams[follows].get('keep', 'matches')}")
        for key in ("start", "method"):
            if c[key] not in methods:
                raise StreamError(f"online.streams.{name}.{key}: {c[key]!r} is not a method in config.yaml "
                                  f"(methods: {', '.join(methods)})")
        if not methods[c["method"]]["losses"]:
            raise StreamError(f"online.streams.{name}.method: {c['method']!r} trains nothing; name a method with losses")
        accept_mode = c.get("accept", "rule")
        if accept_mode == "all" and c["labels"] != "ground_truth":
            raise StreamError(f"online.streams.{name}: accept: all takes every query, right or wrong, so it needs "
                              "labels: ground_truth (the transductive ceiling)")
        if c["labels"] == "ground_truth" and not ground_truth:
            logger.info("online stream %s left out for %s: it trains on true poses, and %s has no ground truth for its "
                        "target queries", name, dataset, dataset)
            continue
        trained = bool(methods[c["start"]]["losses"])
        if accept_mode == "none" and not trained:
            raise StreamError(f"online.streams.{name}: accept: none (the control) replays the few-shot images of its start, "
                              f"but {c['start']!r} is untrained; start it from a trained method")
        for s in online["seeds"]:
            start = c["start"] if not trained or s == base_seed else f"{c['start']}-seed{s}"
            if start not in methods:
                raise StreamError(f"online stream {name} at seed {s} starts from {start!r}, which is not trained; "
                                  f"add {s} to sweeps.seeds")
            stream = name if s == base_seed else f"{name}-seed{s}"
            leader = None if c.get("follows") is None else c["follows"] if s == base_seed else f"{c['follows']}-seed{s}"
            out[stream] = Stream(stream, start, trained, c["method"], s, c["labels"], accept_mode, leader, keep)
    return out


def check_keep(stream: Stream, dataset: str, ground_truth: bool) -> None:
    """A keep rule that reads ground truth (`keep: ground_truth`) is refused, by name, on a
    dataset without it (asked for when the DAG is built, so before any job starts)."""
    if stream.keep == "ground_truth" and not ground_truth:
        raise StreamError(f"online stream {stream.name}: keep: ground_truth judges each update against the validation "
                          f"images' true poses, and {dataset} has no ground truth for its target queries; give the "
                          "stream keep: localization (their registered or accepted poses) or leave it out of online.streams")


def order_file(online: dict, dataset: str) -> str | None:
    """The dataset's stream order file (`online.order` maps datasets to files), or None."""
    return (online.get("order") or {}).get(dataset)


def check_stream_order(online: dict, dataset: str, conditions: list[str], split_path: Path) -> None:
    """The dataset's given stream order against its split, where the split is written
    already (else the first round's job checks it): names it does not hold stop the run
    before any job."""
    path = order_file(online, dataset)
    order = read_order(path)
    if order is None or not Path(split_path).is_file():
        return
    from .splits import read_split

    split = read_split(split_path)
    check_order_names(order, set(split.name), path)
    for c in conditions:
        stream_queries(split, c, online["rounds"], online["order_seed"], order)
