"""Whether a stream keeps an online update or rolls back to the network before it.

Every update's checkpoint is the step of most correct validation matches, step 0 being
the previous network (adaptloc.training). A stream's `keep` rule then decides:

- `matches`: that checkpoint is kept (the matching metric is the only judge);
- `localization`: it is kept only if it localizes the update's validation images better
  than the previous network: more of them with at least `min_inliers` PnP inliers and a
  pose within `agreement` of their label, or as many with more inliers in all; otherwise
  the stream rolls back. The labels are those the update validates with (the few-shot
  registration's poses, or a pseudo-validation image's accepted pose), so the rule reads
  no ground truth, and it judges what the stream is for, localization, where correct
  matches can rise while recall does not;
- `ground_truth`: the same against the validation images' true poses, the oracle of the
  keep rule (what a judge whose labels are all right keeps). A dataset without ground
  truth refuses it before any job starts (adaptloc.online.check_keep).

The validation images are localized as the query chain localizes: the same features,
matcher, retrieved pairs and PnP against the fixed map.
"""
from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from . import logger
from .geometry import Pose, pose_errors

KEEP_RULES = ("matches", "localization", "ground_truth")


@dataclass(frozen=True)
class LocalizationScore:
    """How a network localizes the validation images: how many it localizes within the
    agreement of their reference pose (with at least the inliers asked), their inliers."""

    images: int
    agreeing: int
    inliers: int

    def beats(self, other: "LocalizationScore") -> bool:
        """More images agreeing, or as many with more inliers (a tie rolls back)."""
        return (self.agreeing, self.inliers) > (other.agreeing, other.inliers)


def score_localization(results, reference: dict[str, Pose], *, min_inliers: int, agreement: tuple[float, float],
                       units_per_metre: float = 1.0) -> LocalizationScore:
    """`results` (adaptloc.localization.QueryResult) scored against `reference` poses:
    a result agrees with at least `min_inliers` inliers and a pose within `agreement`
    (metres in the dataset's units, degrees)."""
    agreeing = inliers = 0
    for r in results:
        if r.pose is None or r.estimate.num_inliers < min_inliers:
            continue
        dt, dr = pose_errors(r.pose, reference[r.name])
        if dt <= agreement[0] * units_per_metre and dr <= agreement[1]:
            agreeing += 1
            inliers += int(r.estimate.num_inliers)
    return LocalizationScore(len(results), agreeing, inliers)


@dataclass(frozen=True)
class Judge:
    """What localizing the validation images needs: the fixed map, the reference images'
    features, the retrieved pairs, and the query chain's matching and PnP options."""

    model: Path
    db: Path
    pairs: Path
    num_pairs: int
    matcher: str
    min_similarity: float | None
    map_keypoints_only: bool
    max_keypoints: int | None
    ransac_max_error: float
    min_inliers: int
    agreement: tuple[float, float]


@dataclass(frozen=True)
class JudgeMap:
    """What both networks' localizations share, read once per judged update: the map
    index, the validation images' retrieved pairs and the map keypoints matched onto."""

    index: object  # adaptloc.localization.MapIndex
    pairs: dict[str, list[str]]
    candidates: dict | None


def load_judge_map(judge: Judge, dataset, names: list[str]) -> JudgeMap:
    import pycolmap

    from .io.pairs import read_pairs
    from .localization import MapIndex, map_keypoints
    from .pairs import pairs_by_query

    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(judge.model)), dataset.units_per_metre)
    retrieved = pairs_by_query(read_pairs(judge.pairs), judge.num_pairs)
    return JudgeMap(index, {n: retrieved.get(n, []) for n in names},
                    map_keypoints(judge.model) if judge.map_keypoints_only else None)


def localize_validation(extractor, dataset, names: list[str], judge: Judge, shared: JudgeMap, device, workdir: Path) -> list:
    """The validation images `names` localized with `extractor` as the query chain does."""
    from .features import extract_features
    from .localization import localize_queries
    from .matching import match_features

    features, matches = workdir / "features.h5", workdir / "matches.h5"
    extract_features(extractor, dataset.image_root, names, features, attrs=dict(images="keep rule: validation"))
    match_features(features, [(q, r) for q in names for r in shared.pairs[q]], matches, method=judge.matcher,
                   min_similarity=judge.min_similarity, device=device, features_path1=judge.db,
                   candidates1=shared.candidates, max_keypoints0=judge.max_keypoints)
    return localize_queries([dataset.view(n) for n in names], shared.pairs, features, matches, judge.db, shared.index, {},
                            ransac_max_error=judge.ransac_max_error, min_inliers=0, fallback="none")


def judge_update(net, previous_state: dict, update_state: dict, dataset, names: list[str], reference: dict[str, Pose],
                 judge: Judge, max_keypoints: int) -> tuple[bool, dict]:
    """Whether the update (`update_state` of `net`'s trainable part) localizes the
    validation images `names` better than the previous network (`previous_state`);
    leaves `net` in the state kept. Returns (kept, what the checkpoint records)."""
    from .backbones import LearnedExtractor

    scores, shared = {}, load_judge_map(judge, dataset, names)
    with tempfile.TemporaryDirectory(prefix="keep-") as tmp:
        for which, state in (("previous", previous_state), ("update", update_state)):
            net.trainable_module().load_state_dict(state)
            work = Path(tmp) / which
            work.mkdir()
            results = localize_validation(LearnedExtractor(net, max_keypoints), dataset, names, judge, shared, net.device,
                                          work)
            scores[which] = score_localization(results, reference, min_inliers=judge.min_inliers, agreement=judge.agreement,
                                               units_per_metre=dataset.units_per_metre)
    kept = scores["update"].beats(scores["previous"])
    net.trainable_module().load_state_dict(update_state if kept else previous_state)
    logger.info("keep rule: the update localizes %d of %d validation images within %g m, %g° (%d inliers), the previous "
                "network %d (%d inliers): %s", scores["update"].agreeing, len(names), *judge.agreement,
                scores["update"].inliers, scores["previous"].agreeing, scores["previous"].inliers,
                "kept" if kept else "rolled back")
    return kept, {which: asdict(s) for which, s in scores.items()}
