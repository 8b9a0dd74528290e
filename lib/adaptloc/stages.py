"""One entry per pipeline stage, all of one shape (as hloc's `main`): keyword-only options
and paths in, the stage's outputs written, the main output's path returned. Each is a short
composition of the library's modules. The rule that runs it names its files (in
workflow/rules/; it has the stage's name but for `sfm` -> `reference_model`,
`generate_{name}` -> `generate_dataset` and the `gather_*` rules of the sharded stages) and
its script in workflow/scripts/ is the one call to it. Every option comes resolved from the
validated config (workflow/schemas/config.schema.yaml holds the defaults), so nothing here
has a default of its own.

`dataset` is the adapter's arguments (name, type, root, target_conditions); `splits` are
roles of the few-shot split (train, val, test) a stage works on. Stages that take a
`shard` ('i-of-n', None: all) work on that contiguous chunk of their images, pairs or
queries; the `gather_*` stages join the shards into the unsharded output, byte for byte
(adaptloc.shards).
"""
from __future__ import annotations

from pathlib import Path

import numpy  # noqa: F401  (before anything imports pycolmap: docs/design.md, "Dependencies")

from . import logger
from .datasets import Dataset, load_dataset
from .io.pairs import read_pairs, write_pairs
from .shards import chunk, shard_attrs
from .reproducibility import fix_threads
from .splits import evaluation_queries, read_split


def _names_in(split_path: Path, splits: list[str], condition: str | None = None) -> list[str]:
    """Image names of the split's rows in the roles `splits` (and of `condition`), in file order."""
    split = read_split(split_path)
    rows = split[split.split.isin(splits)]
    if condition is not None:
        rows = rows[rows.condition == condition]
    return rows.name.tolist()


# Dataset side ------------------------------------------------------------------------------

def generate_dataset(*, options: dict, threads: int, output: Path) -> Path:
    """Render a synthetic dataset into `output` (with `threads` render processes unless
    the options fix their number; the images do not depend on it)."""
    from .datasets.synthetic import generate

    options = dict(options or {})
    if options.get("workers") is None:
        options["workers"] = threads
    return generate(Path(output), options)


def split(*, dataset: dict, options: dict, output: Path) -> Path:
    """The few-shot train / val / test roles of every query (splits.csv)."""
    from .splits import make_split, write_split

    return write_split(make_split(load_dataset(**dataset), **options), output)


def manifest(*, dataset: dict, part: str, mode: str, output: Path) -> Path:
    """The files of one part of the dataset (reference | queries) with their size and
    mtime (and sha256 in content mode): what the stages reading that part depend on."""
    from .datasets.manifest import write_manifest

    return write_manifest(dataset["type"], dataset["root"], part, mode, output)


# Reference side ----------------------------------------------------------------------------

def reference_features(*, dataset: dict, backbone: str, options: dict, device: str, threads: int, shard: str | None,
                       output: Path) -> Path:
    """Features of every reference image (learned backbone or SIFT)."""
    fix_threads(threads)
    from .backbones import build_extractor
    from .features import extract_features

    ds = load_dataset(**dataset)
    extractor = build_extractor(backbone, options, device, threads)
    names = chunk([v.name for v in ds.references], shard)
    return extract_features(extractor, ds.image_root, names, output,
                            attrs=dict(dataset=ds.name, images="references", options=dict(options)) | shard_attrs(shard, names))


def reference_pairs(*, dataset: dict, options: dict, output: Path) -> Path:
    """Covisible reference pairs from the known poses (`depth_range` in metres, read from
    the model's scale where it is not in metres: adaptloc.scale)."""
    from .pairs import pairs_from_poses

    ds = load_dataset(**dataset)
    options = dict(options) | dict(depth_range=[d * ds.units_per_metre for d in options["depth_range"]])
    return write_pairs(pairs_from_poses(ds.references, **options), output)


def reference_matches(*, features: Path, pairs: Path, backbone: str, min_similarity: float, device: str, threads: int,
                      shard: str | None, output: Path) -> Path:
    """Matches of the reference pairs: SIFT's ratio test for SIFT, mutual nearest neighbours otherwise."""
    fix_threads(threads)
    from .backbones import resolve_device
    from .matching import match_features

    chosen = chunk(read_pairs(pairs), shard)
    return match_features(features, chosen, output, method="sift" if backbone == "sift" else "mnn",
                          min_similarity=min_similarity, device=resolve_device(device),
                          attrs=dict(backbone=backbone, pairs=str(pairs)) | shard_attrs(shard, chosen))


def reference_model(*, dataset: dict, features: Path, matches: Path, pairs: Path, options: dict, output: Path) -> Path:
    """The fixed-pose 3D model triangulated from the reference matches (a COLMAP folder)."""
    from .sfm import triangulate_model

    ds = load_dataset(**dataset)
    return triangulate_model(ds.references, ds.image_root, features, matches, read_pairs(pairs), output, **options)


def mapping_pairs(*, dataset: dict, features: Path, options: dict, output: Path) -> Path:
    """Pairs of the reference images to map: all of a small set, retrieved beyond it."""
    from .mapping import mapping_pairs as pairs

    names = [v.name for v in load_dataset(**dataset).references]
    return write_pairs(pairs(names, features, exhaustive_max_images=options["exhaustive_max_images"],
                             num_pairs=options["num_pairs"], num_words=options["num_words"], seed=options["seed"]), output)


def mapping_matches(*, features: Path, pairs: Path, max_keypoints: int | None, device: str, threads: int,
                    output: Path) -> Path:
    """SIFT matches of the pairs to map, between the `max_keypoints` coarsest features of
    each image (all of them when None)."""
    fix_threads(threads)
    from .backbones import resolve_device
    from .matching import match_features

    return match_features(features, read_pairs(pairs), output, method="sift", device=resolve_device(device),
                          max_keypoints=max_keypoints,
                          attrs=dict(backbone="sift", pairs=str(pairs), max_keypoints=max_keypoints or "all"))


def mapping(*, dataset: dict, features: Path, matches: Path, pairs: Path, options: dict, output: Path) -> Path:
    """Reference poses and intrinsics of a place without a model: incremental mapping on
    the SIFT features and matches (a COLMAP folder, the reconstruction's own scale)."""
    from .datasets.colmap import REFERENCE
    from .mapping import map_images

    ds = load_dataset(**dataset)
    return map_images(ds.references, ds.camera_sources, ds.image_root / REFERENCE, features, matches, read_pairs(pairs),
                      output, min_num_matches=options["min_num_matches"], min_inliers=options["min_inliers"],
                      init_min_num_inliers=options["init_min_num_inliers"], init_min_tri_angle=options["init_min_tri_angle"],
                      ignore_redundant_points=options["ignore_redundant_points"], seed=options["seed"],
                      shared_cameras=options["shared_cameras"], refine_given_cameras=options["refine_given_cameras"])


def align_model(*, dataset: dict, model: Path, positions: str, origin: list[float] | None, max_error: float, output: Path,
                report: Path) -> Path:
    """The mapped (or one's own) model in the world's frame and metres
    (adaptloc.alignment): aligned to the positions of `positions` (a file of 'name x y z',
    or 'exif': the photos' GPS, east-north-up about `origin` or the first photo)."""
    from .alignment import align_model as align, exif_positions, read_positions
    from .datasets.colmap import REFERENCE

    ds = load_dataset(**dataset)
    names = [v.name for v in ds.references]
    if positions == "exif":
        found = exif_positions(ds.image_root, names, origin)
        logger.info("EXIF GPS in %d of %d reference photos%s", len(found), len(names),
                    "" if len(found) == len(names) else f" (none in {len(names) - len(found)}: aligned on the others)")
        source = f"the EXIF GPS of {ds.image_root / REFERENCE}"
        found = {n.removeprefix(REFERENCE + "/"): xyz for n, xyz in found.items()}
    else:
        found, source = read_positions(Path(positions)), str(positions)
    return align(model, found, output, report, max_error=max_error, source=source)


def vocabulary(*, features: Path, backbone: str, options: dict, threads: int, output: Path) -> Path:
    """Coarse visual words of the reference descriptors (VW-CORAL, CD-SOS, retrieval);
    scikit-learn's k-means sums its inertia over `threads` OpenMP threads."""
    fix_threads(threads)
    from .vocabulary import build_vocabulary

    return build_vocabulary(features, output, **options, attrs=dict(backbone=backbone))


# Query side shared by every method ----------------------------------------------------------

def query_features(*, dataset: dict, split: Path, backbone: str, options: dict, device: str, threads: int, shard: str | None,
                   output: Path) -> Path:
    """The starting network's features of every query (train, val and test)."""
    fix_threads(threads)
    from .backbones import build_extractor
    from .features import extract_features

    ds = load_dataset(**dataset)
    extractor = build_extractor(backbone, options, device)
    names = chunk(read_split(split).name.tolist(), shard)
    return extract_features(extractor, ds.image_root, names, output,
                            attrs=dict(dataset=ds.name, images="queries", method="pretrained", options=dict(options))
                            | shard_attrs(shard, names))


def retrieval_pairs(*, dataset: dict, split: Path, queries: Path, db: Path, vocabulary: Path, options: dict, output: Path) -> Path:
    """Each query's reference images: from the user's pairs file if one is given, else the
    top `num_pairs` by VLAD over the visual words."""
    from .retrieval import global_descriptors, retrieve
    from .vocabulary import read_vocabulary

    ds = load_dataset(**dataset)
    query_names = read_split(split).name.tolist()
    db_names = [v.name for v in ds.references]
    if options["pairs_file"]:
        pairs = read_pairs(options["pairs_file"], known=set(query_names) | set(db_names))
    else:
        centres = read_vocabulary(vocabulary)
        pairs = retrieve(global_descriptors([queries], query_names, centres), global_descriptors([db], db_names, centres),
                         query_names, db_names, options["num_pairs"])
    return write_pairs(pairs, output)


def query_matches(*, queries: Path, db: Path, model: Path, pairs: Path, split: Path, splits: list[str], num_pairs: int,
                  min_similarity: float, map_keypoints_only: bool, max_keypoints: int | None, device: str, method: str,
                  matcher: str, threads: int, shard: str | None, output: Path) -> Path:
    """Matches (`matcher`: mnn or lightglue) of the queries in the roles `splits` to their
    top `num_pairs` retrieved reference images; with `map_keypoints_only`, to the reference
    keypoints that observe a point of the map `model` only; with `max_keypoints`, from each
    query's strongest keypoints only."""
    fix_threads(threads)
    from .backbones import resolve_device
    from .localization import map_keypoints
    from .matching import match_features
    from .pairs import top_pairs

    chosen = chunk(top_pairs(read_pairs(pairs), set(_names_in(split, splits)), num_pairs), shard)
    return match_features(queries, chosen, output, method=matcher, min_similarity=min_similarity, device=resolve_device(device),
                          features_path1=db, candidates1=map_keypoints(model) if map_keypoints_only else None,
                          max_keypoints0=max_keypoints,
                          attrs=dict(method=method, pairs=str(pairs), num_pairs=num_pairs, map_keypoints_only=map_keypoints_only,
                                     query_max_keypoints=max_keypoints or "all") | shard_attrs(shard, chosen))


# Registration of the few-shot images ---------------------------------------------------------

def registration_features(*, dataset: dict, split: Path, options: dict, threads: int, output: Path) -> Path:
    """SIFT features of the few-shot train and val images."""
    from .backbones import build_extractor
    from .features import extract_features

    ds = load_dataset(**dataset)
    extractor = build_extractor("sift", options, num_threads=threads)
    return extract_features(extractor, ds.image_root, _names_in(split, ["train", "val"]), output,
                            attrs=dict(dataset=ds.name, images="registration (train, val)", options=dict(options)))


def registration_matches(*, queries: Path, db: Path, model: Path, pairs: Path, num_pairs: int, map_keypoints_only: bool,
                         threads: int, shard: str | None, output: Path) -> Path:
    """SIFT matches of the few-shot images to their retrieved reference images; with
    `map_keypoints_only`, to the reference keypoints that observe a point of the SIFT
    model `model` only (the others can give no 2D–3D correspondence)."""
    fix_threads(threads)
    from .io.h5 import list_groups, open_h5
    from .localization import map_keypoints
    from .matching import match_features
    from .pairs import top_pairs

    with open_h5(queries) as f:
        names = set(list_groups(f))
    chosen = chunk(top_pairs(read_pairs(pairs), names, num_pairs), shard)
    return match_features(queries, chosen, output, method="sift", features_path1=db,
                          candidates1=map_keypoints(model) if map_keypoints_only else None,
                          attrs=dict(pairs=str(pairs), num_pairs=num_pairs, map_keypoints_only=map_keypoints_only)
                          | shard_attrs(shard, chosen))


def registration(*, dataset: dict, condition: str, split: Path, features: Path, matches: Path, pairs: Path, model: Path,
                 learned_features: Path, learned_matches: Path, learned_model: Path, learned_pairs: int, options: dict,
                 output: Path) -> Path:
    """Each few-shot image of `condition` localized against the SIFT model, kept if it has
    `min_inliers` inliers (and, with `verify`, the learned features support its pose)."""
    from .pairs import pairs_by_query
    from .registration import LearnedCheck, register_images, write_registrations

    ds = load_dataset(**dataset)
    table = read_split(split)
    table = table[(table.condition == condition) & (table.split != "test")]
    results = register_images(
        [ds.view(n) for n in table.name], dict(zip(table.name, table.split)),
        pairs_by_query(read_pairs(pairs), options["num_pairs"]), features, matches, model,
        min_inliers=options["min_inliers"], refine_with_gt=options["refine_with_gt"],
        ransac_max_error=options["ransac_max_error"],
        learned=LearnedCheck(learned_features, learned_matches, learned_model, learned_pairs) if options["verify"] else None,
        units_per_metre=ds.units_per_metre,
    )
    return write_registrations(results, output, attrs=dict(dataset=ds.name, condition=condition, options=options))


def correspondences(*, dataset: dict, condition: str, registration: Path, model: Path, features: Path, vocabulary: Path,
                    options: dict, min_train_images: int, output: Path) -> Path:
    """Training correspondences of the kept images: reference keypoints of map points
    projected into each image with its registered pose, with their visual words. A
    condition whose training images registered too few gets a file with no pair that says
    why (attribute `not_adapted`): its methods keep the starting network, saying so, and
    the other conditions go on."""
    from .correspondences import build_correspondences, write_correspondences
    from .registration import TooFewImagesError, check_enough_kept, read_registrations
    from .vocabulary import read_vocabulary

    ds = load_dataset(**dataset)
    registrations = read_registrations(registration)
    try:
        check_enough_kept(registrations, min_train_images, registration)
    except TooFewImagesError as error:
        logger.warning("%s is not adapted: %s", condition, error)
        return write_correspondences([], [], output, attrs=dict(dataset=ds.name, condition=condition, options=options,
                                                                not_adapted=str(error)))
    targets = [(r.name, r.split, ds.view(r.name).camera, r.training_pose) for r in registrations if r.kept]
    pairs = build_correspondences(targets, model, {v.name: v.pose for v in ds.references}, features,
                                  read_vocabulary(vocabulary), **options)
    return write_correspondences(pairs, targets, output, attrs=dict(dataset=ds.name, condition=condition, options=options))


def gather_features(*, parts: list[Path], output: Path) -> Path:
    """Feature shards (of reference_features, query_features, adapted_query_features) into one file."""
    from .shards import gather_features as gather

    return gather(parts, output)


def gather_matches(*, parts: list[Path], output: Path) -> Path:
    """Match shards (of reference_matches, query_matches, registration_matches) into one file."""
    from .shards import gather_matches as gather

    return gather(parts, output)


# Adaptation ----------------------------------------------------------------------------------

def loss_statistics(*, dataset: dict, backbone: str, backbone_options: dict, options: dict, device: str,
                    correspondences: Path, features: Path, split: Path | None, threads: int, output: Path) -> Path:
    """Every loss's mean, std and gradient norm under the starting network (CSV)."""
    fix_threads(threads)
    from .adaptation import measure_statistics

    return measure_statistics(dataset=dataset, backbone=backbone, backbone_options=backbone_options, options=options,
                              device=device, correspondences=correspondences, features=features, split=split, output=output)


def adapt(*, dataset: dict, backbone: str, backbone_options: dict, method: dict, device: str, correspondences: Path,
          features: Path, statistics: Path | None, split: Path | None, threads: int, model: Path, log: Path) -> Path:
    """Train the last layer with one method's losses for one target condition (model.pt,
    training_log.csv)."""
    fix_threads(threads)
    from .adaptation import train_method
    from .methods import MethodSpec

    return train_method(dataset=dataset, backbone=backbone, backbone_options=backbone_options,
                        method=MethodSpec.from_param(method), device=device, correspondences=correspondences,
                        features=features, statistics=statistics, split=split, model=model, log=log)


def adapted_query_features(*, dataset: dict, split: Path, splits: list[str], backbone: str, options: dict, device: str,
                           models: list[Path], method: str, threads: int, shard: str | None, output: Path) -> Path:
    """Features of the queries in the roles `splits`, each condition's with the model
    adapted for it (`models`: one per target condition, in config order)."""
    fix_threads(threads)
    from .features import extract_adapted

    mine = chunk([(c, n) for c, names in evaluation_queries(read_split(split), splits).items() for n in names], shard)
    by_condition: dict[str, list[str]] = {}
    for c, n in mine:
        by_condition.setdefault(c, []).append(n)
    return extract_adapted(dataset=dataset, backbone=backbone, options=options, device=device, names=by_condition,
                           models=dict(zip(dataset["target_conditions"], models)), output=output,
                           attrs=dict(dataset=dataset["name"], images=" and ".join(splits), method=method, options=dict(options))
                           | shard_attrs(shard, [n for _, n in mine]))


# Localization and evaluation -----------------------------------------------------------------

def localize(*, dataset: dict, method: str, split: Path, splits: list[str], features: Path, matches: Path, pairs: Path,
             db: Path, model: Path, options: dict, shard: str | None, poses: Path, log: Path) -> Path:
    """Poses of the queries in the roles `splits` against the fixed map (submission file
    `poses`, per-query log `log`)."""
    from .localization import run_localization
    from .pairs import pairs_by_query

    ds = load_dataset(**dataset)
    names = chunk(_names_in(split, splits), shard)
    run_localization(ds, names, pairs_by_query(read_pairs(pairs), options["num_pairs"]), features, matches, db, model,
                     options, poses, log, attrs=dict(dataset=ds.name, method=method, options=options) | shard_attrs(shard, names))
    return Path(poses)


def gather_localization(*, poses_parts: list[Path], log_parts: list[Path], poses: Path, log: Path) -> Path:
    """Localization shards into one submission file and one log."""
    from .shards import gather_localization as gather

    return gather(list(zip(poses_parts, log_parts)), poses, log)


def evaluate(*, dataset: dict, method: str, split: Path, splits: list[str], conditions: list[str] | None, poses: Path,
             thresholds: list, recall: Path, errors: Path) -> Path:
    """Pose recall of one method's queries in the roles `splits` (of `conditions`; None:
    all) at each threshold, and the per-query errors."""
    from .evaluation import method_recall, write_csv
    from .io.poses import read_poses

    ds = load_dataset(**dataset)
    names = evaluation_queries(read_split(split), splits)
    if conditions is not None:
        names = {c: v for c, v in names.items() if c in conditions}
    table, per_query = method_recall(method, ds, names, read_poses(poses), [tuple(t) for t in thresholds])
    write_csv(per_query, errors)
    return write_csv(table, recall)


def recall_table(*, inputs: list[Path], output: Path) -> Path:
    """The methods' recall tables in one."""
    from .evaluation import aggregate, write_csv

    return write_csv(aggregate(inputs), output)


def comparisons(*, errors: dict[str, list[Path]], pairs: list[list[str]], thresholds: list, made: list[Path],
                table: Path, markdown: Path) -> Path:
    """Paired comparisons (adaptloc.comparison) of each (method, baseline) in `pairs` over
    the same queries; `errors`: each method's errors.csv, one per training seed; `made`:
    the files their numbers come from (how they were made closes the Markdown)."""
    import pandas as pd

    from .comparison import compare, comparison_markdown
    from .evaluation import write_csv
    from .io.files import atomic_write

    runs = {m: [pd.read_csv(p) for p in paths] for m, paths in errors.items()}
    df = compare(runs, [tuple(p) for p in pairs], [tuple(t) for t in thresholds])
    write_csv(df, table)
    with atomic_write(markdown) as tmp:
        tmp.write_text(comparison_markdown(df) + made_lines(made))
    for row in df.itertuples():
        logger.info("%s vs %s, %s at (%g m, %g°): %+.1f points [%+.1f, %+.1f], %d gained, %d lost, p = %.2g", row.method,
                    row.baseline, row.condition, row.threshold_m, row.threshold_deg, row.difference, row.ci_low, row.ci_high,
                    row.gained, row.lost, row.p_value)
    return Path(table)


def sweep_table(*, inputs: list[Path], columns: list[dict], made: list[Path], sweep: str, table: Path,
                markdown: Path) -> Path:
    """A sweep's points in one table (CSV and Markdown, with how its inputs were made)."""
    from .evaluation import write_csv
    from .io.files import atomic_write
    from .sweeps import SWEEP_KEYS, sweep_markdown
    from .sweeps import sweep_table as points_table

    df = points_table(list(zip(inputs, columns)))
    write_csv(df, table)
    with atomic_write(markdown) as tmp:
        tmp.write_text(sweep_markdown(df, SWEEP_KEYS[sweep]) + made_lines(made))
    return Path(table)


def conditions_table(*, seeds: Path, comparisons: Path, models: dict[str, list[str]], conditions: list[str],
                     made: list[Path], table: Path, markdown: Path, figure: Path) -> Path:
    """The paper's per-condition table (adaptloc.per_condition) from the seeds sweep
    (`seeds`, `comparisons`) and the trained models per condition (`models`: path ->
    [method, condition], read for which kept the starting network): CSV, Markdown and a
    figure."""
    import pandas as pd

    from .evaluation import write_csv
    from .io.files import atomic_write
    from .per_condition import conditions_figure, conditions_markdown, conditions_table as table_of, not_adapted

    models = {p: tuple(mc) for p, mc in models.items()}
    df = table_of(pd.read_csv(seeds), pd.read_csv(comparisons), conditions, {m for m, _ in models.values()},
                  not_adapted(models))
    write_csv(df, table)
    with atomic_write(markdown) as tmp:
        tmp.write_text(conditions_markdown(df) + made_lines(made))
    conditions_figure(df, figure)
    return Path(table)


# Report ---------------------------------------------------------------------------------------

def made_lines(made: list[Path]) -> str:
    """A report's last lines: how the files its numbers come from were made and, where
    they may differ from another machine's or were not all made alike, why
    (adaptloc.provenance)."""
    from .provenance import summarize

    line, notes = summarize(made)
    return f"\n{line}\n" + "".join(f"\nNote: {n}.\n" for n in notes)


def report_recall(*, recall: Path, comparisons: Path, made: list[Path], models: dict[str, list[str]], table: Path,
                  bars: Path) -> Path:
    """The recall table as Markdown, followed by the paired comparisons, the trained
    methods that kept the starting network on a condition (`models`: path -> [method,
    condition]) and how the files its numbers come from (`made`) were made, and as bars."""
    import pandas as pd

    from .comparison import comparison_markdown
    from .io.files import atomic_write
    from .per_condition import not_adapted
    from .report import recall_bars, recall_markdown

    df = pd.read_csv(recall)
    kept = "".join(f"\nNot adapted: {m} on {c} is the starting network: {why}.\n"
                   for (m, c), why in not_adapted({p: tuple(mc) for p, mc in models.items()}).items())
    with atomic_write(table) as tmp:
        tmp.write_text(recall_markdown(df) + "\n" + comparison_markdown(pd.read_csv(comparisons)) + kept + made_lines(made))
    recall_bars(df, bars)
    return Path(table)


def report_inliers(*, dataset: dict, logs: dict[str, Path], split: Path, min_inliers: int, table: Path, markdown: Path,
                   figure: Path) -> Path:
    """Per test query and method, its localization inliers and whether it passes the
    registration's check (`min_inliers`): whether adaptation helped, without ground truth."""
    from .io.files import atomic_write
    from .report import inlier_boxes, inlier_markdown, inlier_table

    df = inlier_table(logs, read_split(split), min_inliers, load_dataset(**dataset).submission_name)
    with atomic_write(table) as tmp:
        df.to_csv(tmp, index=False)
    with atomic_write(markdown) as tmp:
        tmp.write_text(inlier_markdown(df, min_inliers))
    inlier_boxes(df, min_inliers, figure)
    logger.info("inliers of %d queries by %d methods: %s", df.name.nunique(), df.method.nunique(), markdown)
    return Path(markdown)


def report_training(*, dataset: dict, logs: dict[str, Path], shown: str, split: Path, before: Path, after: Path,
                    features_before: Path, features_after: Path, db: Path, model: Path, curves: Path, matches: Path) -> Path:
    """Training curves of every trained method, and the inlier matches of a representative
    test query before and after adaptation (the `shown` method)."""
    from .report import qualitative_matches, training_curves

    training_curves(logs, curves)
    ds: Dataset = load_dataset(**dataset)
    condition = ds.target_conditions[0]
    tests = _names_in(split, ["test"], condition)
    qualitative_matches(ds, condition, tests, shown, before=before, after=after, features_before=features_before,
                        features_after=features_after, db=db, model=model, output=matches)
    logger.info("report figures: %s, %s", curves, matches)
    return Path(curves)


# Online adaptation from the query stream (adaptloc.online) -----------------------------------
# `batch` is 'round{r}' (the r-th chunk of every target condition's stream) or 'after'
# (every test query, re-localized with the final networks).

def _batch_names(dataset: dict, split: Path, stream: dict, batch: str) -> dict[str, list[str]]:
    from .online import read_order, round_names

    return round_names(read_split(split), dataset["target_conditions"], stream["rounds"], stream["order_seed"],
                       read_order(stream["order"]), batch)


def online_features(*, dataset: dict, split: Path, stream: dict, batch: str, backbone: str, options: dict, device: str,
                    models: list[Path], threads: int, output: Path) -> Path:
    """Features of one batch's queries, each condition's with the stream's current network
    (`models`, one per target condition; none: the starting network is the pretrained one)."""
    fix_threads(threads)
    from .backbones import build_extractor
    from .features import extract_adapted, extract_features

    names = _batch_names(dataset, split, stream, batch)
    attrs = dict(dataset=dataset["name"], images=f"online {batch}", method=stream["name"], options=dict(options))
    if models:
        return extract_adapted(dataset=dataset, backbone=backbone, options=options, device=device, names=names,
                               models=dict(zip(dataset["target_conditions"], models)), output=output, attrs=attrs)
    ds = load_dataset(**dataset)
    return extract_features(build_extractor(backbone, options, device), ds.image_root, [n for v in names.values() for n in v],
                            output, attrs=attrs)


def online_matches(*, queries: Path, db: Path, model: Path, pairs: Path, split: Path, dataset: dict, stream: dict, batch: str,
                   num_pairs: int, min_similarity: float, map_keypoints_only: bool, max_keypoints: int | None, matcher: str,
                   device: str, threads: int, output: Path) -> Path:
    """Matches of one batch's queries to their top `num_pairs` retrieved reference images,
    as the query chain matches them (`query_matches`: with `map_keypoints_only`, to the
    reference keypoints that observe a point of the map `model` only; with `max_keypoints`,
    from each query's strongest keypoints only)."""
    fix_threads(threads)
    from .backbones import resolve_device
    from .localization import map_keypoints
    from .matching import match_features
    from .pairs import top_pairs

    names = {n for v in _batch_names(dataset, split, stream, batch).values() for n in v}
    return match_features(queries, top_pairs(read_pairs(pairs), names, num_pairs), output, method=matcher,
                          min_similarity=min_similarity, device=resolve_device(device), features_path1=db,
                          candidates1=map_keypoints(model) if map_keypoints_only else None, max_keypoints0=max_keypoints,
                          attrs=dict(method=stream["name"], batch=batch, pairs=str(pairs), num_pairs=num_pairs,
                                     map_keypoints_only=map_keypoints_only, query_max_keypoints=max_keypoints or "all"))


def online_localize(*, dataset: dict, split: Path, stream: dict, batch: str, features: Path, matches: Path, pairs: Path,
                    db: Path, model: Path, options: dict, poses: Path, log: Path) -> Path:
    """Poses of one batch's queries against the fixed map (submission file, per-query log)."""
    from .localization import run_localization
    from .pairs import pairs_by_query

    ds = load_dataset(**dataset)
    names = [n for v in _batch_names(dataset, split, stream, batch).values() for n in v]
    run_localization(ds, names, pairs_by_query(read_pairs(pairs), options["num_pairs"]), features, matches, db, model,
                     options, poses, log, attrs=dict(dataset=ds.name, method=stream["name"], batch=batch, options=options))
    return Path(poses)


def online_labels(*, dataset: dict, condition: str, split: Path, stream: dict, round: int, features: Path, matches: Path,
                  pairs: Path, poses: Path, localization: Path, model: Path, db: Path, vocabulary: Path,
                  num_pairs: int, ransac_max_error: float, options: dict, followed: Path | None, fewshot: Path | None,
                  acceptance: Path, correspondences: Path) -> Path:
    """The acceptance rule on one round's queries of `condition` (acceptance CSV) and the
    pseudo-label correspondences of the accepted ones (the few-shot correspondences' file
    layout, each image's role as its split); a stream that follows another accepts the
    queries that stream accepted (`followed`: its acceptance of the round). A stream whose
    start has no validation image on this condition (no labelled image, or `fewshot`, its
    start's correspondences, say it is not adapted there) holds out a share of the
    accepted images to validate on (`pseudo_validation`)."""
    from .correspondences import build_correspondences, not_adapted_reason, write_correspondences
    from .online import accept_round, label_targets, write_acceptance
    from .pairs import pairs_by_query
    from .vocabulary import read_vocabulary

    ds = load_dataset(**dataset)
    names = _batch_names(dataset, split, stream, f"round{round}")[condition]
    pseudo = stream["validation"] == "pseudo" or bool(fewshot and not_adapted_reason(fewshot))
    if pseudo and stream["validation"] != "pseudo":
        logger.warning("%s is not adapted on %s: the stream validates on %.0f %% of its accepted images instead",
                       stream["start"], condition, 100 * stream["pseudo_validation"])
    rows = accept_round(ds, names, condition, round, pairs_by_query(read_pairs(pairs), num_pairs), features, matches, poses,
                        localization, model, min_inliers=stream["min_inliers"], half_min_inliers=stream["half_min_inliers"],
                        agreement=tuple(stream["agreement"]), ransac_max_error=ransac_max_error, mode=stream["accept"],
                        # Streams from a few-shot method validate on its validation images: every accepted image trains.
                        pseudo_validation=stream["pseudo_validation"] if pseudo else 0.0,
                        seed=stream["order_seed"], followed=followed_names(stream, followed))
    write_acceptance(rows, acceptance)
    targets = label_targets(ds, rows, poses, stream["labels"])
    found = build_correspondences(targets, model, {v.name: v.pose for v in ds.references}, db, read_vocabulary(vocabulary),
                                  **options) if targets else []
    write_correspondences(found, targets, correspondences,
                          attrs=dict(dataset=ds.name, condition=condition, stream=stream["name"], round=round,
                                     labels=stream["labels"], options=options))
    return Path(correspondences)


def followed_names(stream: dict, followed: Path | None) -> tuple[str, set[str]] | None:
    """(the followed stream, the queries it accepted in a round), from its acceptance CSV."""
    if followed is None:
        return None
    from .online import read_acceptance

    rows = read_acceptance(followed)
    return stream["follows"], set(rows[rows.accepted].name)


def followed_updated(stream: dict, followed: Path | None) -> tuple[str, bool] | None:
    """(the followed stream, whether its update of the round trained), from its checkpoint."""
    if followed is None:
        return None
    from .io.checkpoints import load_checkpoint

    return stream["follows"], bool(load_checkpoint(followed).get("trained", True))


def online_adapt(*, dataset: dict, backbone: str, backbone_options: dict, method: dict, stream: dict, device: str,
                 previous: Path | None, rounds: list[Path], fewshot: Path | None, fewshot_shots: list[int] | None,
                 split: Path | None, statistics: Path | None, features: Path, followed: Path | None, threads: int,
                 model: Path, log: Path, judge: dict | None = None) -> Path:
    """One update of the stream after a round (adaptloc.adaptation.train_round); a control
    that follows a stream updates where it did (`followed`: its checkpoint of the round).
    `judge`: for a keep rule that localizes the validation images, the map, retrieved pairs
    and the query chain's options (adaptloc.keep.Judge's fields)."""
    fix_threads(threads)
    from .adaptation import train_round
    from .keep import Judge
    from .methods import MethodSpec

    return train_round(dataset=dataset, backbone=backbone, backbone_options=backbone_options,
                       method=MethodSpec.from_param(method), device=device, seed=stream["seed"], steps=stream["steps"],
                       accept=stream["accept"], previous=previous, rounds=rounds, fewshot=fewshot,
                       fewshot_shots=tuple(fewshot_shots) if fewshot_shots else None, split=split, statistics=statistics,
                       features=features, model=model, log=log, fewshot_share=stream.get("fewshot_share"),
                       followed=followed_updated(stream, followed), keep=stream.get("keep", "matches"),
                       judge=Judge(**dict(judge, agreement=tuple(judge["agreement"]))) if judge else None)


def online_poses(*, parts: list[Path], output: Path) -> Path:
    """The rounds' poses in one submission file: each query with the pose it got on arrival."""
    from .io.poses import read_poses, write_poses

    poses = {}
    for p in parts:
        poses |= read_poses(p)
    return write_poses(poses, output)


def online_rounds(*, stream: dict, acceptance: list[Path], logs: list[Path], models: list[Path], errors: Path,
                  thresholds: list, output: Path) -> Path:
    """The round table of a stream: per condition and round, queries localized, accepted
    (right / wrong against ground truth where known: the log's only use of it), what the
    update kept, and the round's recall on arrival (from the stream's errors.csv)."""
    import pandas as pd

    from .evaluation import write_csv
    from .io.checkpoints import load_checkpoint
    from .online import read_acceptance, round_row

    per_query = pd.read_csv(errors)
    rows = []
    for acc, log, model in zip(acceptance, logs, models):
        df = read_acceptance(acc)
        meta = {k: v for k, v in load_checkpoint(model, keys=("state_dict",)).items() if k != "state_dict"}
        row = round_row(stream["name"], str(df.condition.iloc[0]), int(df["round"].iloc[0]), df, log, meta)
        mine = per_query[per_query.name.isin(df.name)]
        for t, d in thresholds:
            ok = (mine.position_error_m <= t) & (mine.rotation_error_deg <= d)
            row[f"recall_{t:g}m_{d:g}deg"] = 100.0 * ok.mean() if mine.position_error_m.notna().any() else float("nan")
        rows.append(row)
    table = pd.DataFrame(rows)
    if not table.accepted.sum():
        logger.warning("stream %s accepted no query in any round: its poses are the starting network's (%s); "
                       "lower online.min_inliers or widen online.agreement", stream["name"], stream["start"])
    return write_csv(table, output)


def online_table(*, runs: list[dict], pairs: list[list[str]], rounds: list[Path], made: list[Path], thresholds: list,
                 table: Path, comparisons: Path, markdown: Path) -> Path:
    """The online streams beside the methods they start from: recall (online.csv, the
    recall.csv columns with `scored` and `seed`), paired comparisons over the same queries
    and seeds (online_comparisons.csv), and the report (mean ± std over seeds, the paired
    differences, each stream's round table)."""
    import pandas as pd

    from .comparison import compare, comparison_markdown
    from .evaluation import RECALL_COLUMNS, write_csv
    from .io.files import atomic_write
    from .sweeps import sweep_markdown

    recall = pd.concat([pd.read_csv(r["recall"])[RECALL_COLUMNS].assign(method=r["label"], scored=r["scored"], seed=r["seed"])
                        for r in runs], ignore_index=True)
    recall = recall[["method", "scored", "seed", *RECALL_COLUMNS[1:]]]
    write_csv(recall, table)
    errors: dict[str, list] = {}
    for r in sorted(runs, key=lambda r: (r["label"], r["seed"] if r["seed"] is not None else -1)):
        errors.setdefault(r["label"], []).append(pd.read_csv(r["errors"]))
    paired = compare(errors, [tuple(p) for p in pairs], [tuple(t) for t in thresholds])
    write_csv(paired, comparisons)
    parts = ["## Recall\n", sweep_markdown(recall.drop(columns="seed"), ["method", "scored"]),
             "\n## Paired differences\n", comparison_markdown(paired), "\n## Rounds\n"]
    for path in rounds:
        df = pd.read_csv(path)
        parts.append(f"\n### {df.stream.iloc[0]}\n\n" + _markdown_table(df.drop(columns="stream")))
    parts.append(made_lines(made))
    with atomic_write(markdown) as tmp:
        tmp.write_text("\n".join(parts))
    return Path(table)


def _markdown_table(df) -> str:
    def fmt(v):
        return "–" if v != v else (f"{v:.3g}" if isinstance(v, float) else str(v))

    lines = ["| " + " | ".join(df.columns) + " |", "|" + " --- |" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"
