# Helpers that name files; no logic beyond that.
import re
from pathlib import Path

from adaptloc import logger
from adaptloc import methods as method_options
from adaptloc.config import canonical
from adaptloc.datasets.manifest import fingerprint
from adaptloc.datasets.ground_truth import ground_truth_expected
from adaptloc.datasets.synthetic.options import check_target_conditions
from adaptloc.online import check_keep, check_stream_order, order_file, resolve_streams
from adaptloc.io.colmap import has_model
from adaptloc.shards import shard_names
from adaptloc.comparison import default_pairs
from adaptloc.alignment import check_place_frame
from adaptloc.sweeps import SWEEPS, normalize_methods, sweep_methods, sweep_points, trained

DATASETS = config["datasets"]
SHARDS = config["shards"]
SYNTHETIC_DATASETS = [d for d, c in DATASETS.items() if c["type"] == "synthetic"]
for _d in SYNTHETIC_DATASETS:
    check_target_conditions(_d, DATASETS[_d]["target_conditions"], DATASETS[_d]["synthetic"])
# What `snakemake` with no target builds: the embedded datasets, which need no download.
DEMO_DATASETS = SYNTHETIC_DATASETS[:1]
# The methods of the main table, then those the sweeps add (their own targets, not `all`).
MAIN_METHODS = normalize_methods(config["methods"])
METHODS = MAIN_METHODS | sweep_methods(MAIN_METHODS, config["sweeps"])
# Per dataset: every trained method resolved (adaptloc.methods.MethodSpec), and the loss
# statistics its 'auto' weights read: file name -> the options they are measured with.
SPECS = {d: method_options.method_specs(config["training"], c["backbone"], METHODS, c["split"]["seed"]) for d, c in DATASETS.items()}
STATISTICS = {d: method_options.statistics_specs(config["training"], c["backbone"], METHODS, c["split"]["seed"]) for d, c in DATASETS.items()}


# Every stream name a dataset may have (the wildcard's values; STREAMS below leaves out,
# per dataset, the streams that read ground truth it lacks).
STREAM_NAMES = {s for c in DATASETS.values() for s in resolve_streams(config["online"], METHODS, config["training"][c["backbone"]]["seed"])}


wildcard_constraints:
    dataset="|".join(DATASETS),
    backbone="xfeat|d2net|disk|sift",
    condition="[^/]+",
    method="|".join(map(re.escape, METHODS)) or "no-method",
    trained="|".join(re.escape(m) for m, c in METHODS.items() if c["losses"]) or "no-trained-method",
    sweep="|".join(SWEEPS),
    shots=r"\d+",
    part="reference|queries",
    shard=r"\d+-of-\d+",
    stream="|".join(sorted(map(re.escape, STREAM_NAMES))) or "no-stream",
    batch=r"round\d+|after",
    round=r"\d+",
    statistics="|".join(sorted({re.escape(g) for groups in STATISTICS.values() for g in groups})) or "no-statistics",


def scored(dataset):
    """Whether every target condition has ground truth in the model's frame (a place mapped
    from scratch and not aligned to the world has none: load_colmap)."""
    c = DATASETS[dataset]
    if unaligned_map(dataset):
        return False
    return all(ground_truth_expected(c["type"], c["root"], t) for t in c["target_conditions"])


def own_model(dataset):
    """The user's reference_model/ of a colmap dataset where it holds a model (decided when
    the DAG is built), else None."""
    own = Path(DATASETS[dataset]["root"]) / "reference_model"
    return str(own) if has_model(own) else None


def unaligned_model(dataset):
    """A place's model before any alignment: the user's own, else the mapping rule's."""
    return own_model(dataset) or f"results/{dataset}/sfm/mapped"


def place_model(dataset):
    """A colmap dataset's reference model: its unaligned model (unaligned_model), aligned to
    the world where the dataset gives the references' positions (the alignment rule's)."""
    return f"results/{dataset}/sfm/aligned" if DATASETS[dataset].get("positions") else unaligned_model(dataset)


def unaligned_map(dataset):
    """A place whose model is in its own frame and units: not aligned to positions, and not
    one's own model declared in metres (datasets.*.reference_model_in_metres)."""
    c = DATASETS[dataset]
    return c["type"] == "colmap" and not c.get("positions") and not (own_model(dataset) and c["reference_model_in_metres"])


# Per dataset: the online streams at every seed (adaptloc.online.Stream); a given stream
# order is checked against each dataset's split where one is written already.
ONLINE = config["online"]
STREAMS = {d: resolve_streams(ONLINE, METHODS, config["training"][c["backbone"]]["seed"], dataset=d, ground_truth=scored(d))
           for d, c in DATASETS.items()}
for _d, _c in DATASETS.items():
    check_stream_order(ONLINE, _d, _c["target_conditions"], Path(f"results/{_d}/splits.csv"))
    if DATASETS[_d]["type"] == "colmap":
        check_place_frame(_d, DATASETS[_d], bool(own_model(_d)))
    if unaligned_map(_d):
        logger.warning("%s's model is in its own frame and units, not metres: pairs.depth_range and "
                       "online.agreement are read from its scale (its median depth taken as mapping.unaligned_median_depth "
                       "= %g m) and ground truth is not scored; give datasets.%s.positions (a file of 'name x y z', or "
                       "exif) to align it to the world", _d, config["mapping"]["unaligned_median_depth"], _d)


def dataset_params(wildcards):
    """What the adapter needs to load a dataset (its entry in config.yaml); a place of
    one's own (colmap) also the model of its reference poses and its cameras per folder."""
    c = DATASETS[wildcards.dataset]
    params = dict(name=wildcards.dataset, type=c["type"], root=c["root"], target_conditions=c["target_conditions"])
    if c["type"] == "colmap":
        model = place_model(wildcards.dataset)
        params |= dict(model=model, cameras=c["cameras"], metric=not unaligned_map(wildcards.dataset))
        if unaligned_map(wildcards.dataset):  # its metres are read from its scale (adaptloc.scale)
            params["assumed_median_depth"] = config["mapping"]["unaligned_median_depth"]
    return canonical(params)


def positions_file(w):
    """The positions file a place is aligned to (none for EXIF GPS: the photos are the manifest's)."""
    positions = DATASETS[w.dataset].get("positions")
    return [positions] if positions and positions != "exif" else []


def maps_itself(dataset):
    """A colmap dataset without a model of its own: the mapping rule gives its poses."""
    return DATASETS[dataset]["type"] == "colmap" and not own_model(dataset)


def mapping_options(*keys):
    """The mapping options a stage reads (only those: changing another reruns nothing of it)."""
    return canonical({k: config["mapping"][k] for k in keys})


def mapped_model(w):
    """The model a colmap dataset's stages load where the workflow makes it (mapped or
    aligned; its references have poses only then), else nothing."""
    model = place_model(w.dataset)
    return [model] if DATASETS[w.dataset]["type"] == "colmap" and model.startswith("results/") else []


def extracted_before_mapping(w):
    """SIFT of a place that maps itself: extracted from every reference photo before the
    mapping, which reads the same file as the registration map (one extraction)."""
    return w.backbone == "sift" and maps_itself(w.dataset)


def reference_features_manifest(w):
    if extracted_before_mapping(w):
        return [f"results/{w.dataset}/manifest/reference.csv"]
    return manifest("reference")(w)


def reference_features_dataset(w):
    return unposed_dataset_params(w) if extracted_before_mapping(w) else dataset_params(w)


def unposed_dataset_params(w):
    """The dataset before mapping: reference images with intrinsics from the config or EXIF."""
    params = dataset_params(w) | dict(model=None, metric=False)
    params.pop("assumed_median_depth", None)  # no model, no scale: changing it reruns nothing before mapping
    return canonical(params)


def dataset_files(wildcards):
    """The dataset folders the manifest lists: generated for synthetic datasets, placed by
    the user otherwise (a missing one stops the run with its path)."""
    c = DATASETS[wildcards.dataset]
    root = Path(c["root"])
    if c["type"] == "robotcar":
        return [root / "images", root / "intrinsics", root / "3D-models"]
    if c["type"] == "synthetic":
        return [root]
    if c["type"] == "colmap":
        return [root / "reference", *(root / t for t in c["target_conditions"])]
    return [root / "images_upright", root / "queries", root / "3D-models"]


def learned_backbone(w):
    """The dataset's learned backbone (xfeat, d2net): its map localizes, its last layer adapts."""
    return DATASETS[w.dataset]["backbone"]


def learned_backbone_options(w):
    return canonical(config["backbones"][learned_backbone(w)])


def learned_db_features(w):
    return f"results/{w.dataset}/features/{learned_backbone(w)}-db.h5"


def learned_map(w):
    return f"results/{w.dataset}/sfm/{learned_backbone(w)}"


def vocabulary_file(w):
    return f"results/{w.dataset}/vocabulary/{learned_backbone(w)}.h5"


def manifest(*parts):
    """The dataset manifest parts a stage reads (results/{dataset}/manifest/{part}.csv):
    stages take these instead of the dataset folders, whose mtimes miss a repaired file.
    Every stage that loads the dataset takes them, so a place to be mapped adds its mapped
    model here (the mapping rules name the reference manifest by path instead)."""
    return lambda w: [f"results/{w.dataset}/manifest/{p}.csv" for p in parts] + mapped_model(w)


def split_list(w):
    """The split's list file where the config names one (split.file), so that editing it
    redraws the split."""
    listed = DATASETS[w.dataset]["split"].get("file")
    return [listed] if listed else []


def manifest_fingerprint(w):
    """The manifest rule's rerun trigger, computed now, at DAG build (library:
    adaptloc.datasets.manifest). A synthetic dataset is the generate rule's output, which
    may not exist yet: a constant, or every run after the first would rerun everything."""
    c = DATASETS[w.dataset]
    if c["type"] == "synthetic":
        return "generated"
    return fingerprint(c["type"], c["root"], w.part, config["manifest"])


def training_inputs(w, method):
    """What training reads: the target images, the correspondences, the fixed reference
    features, and the split where a number of shots picks the training images."""
    inputs = dict(
        dataset=manifest("queries")(w),
        correspondences=f"results/{w.dataset}/correspondences/{w.condition}.h5",
        features=learned_db_features(w),
    )
    if SPECS[w.dataset][method].shots:
        inputs["split"] = f"results/{w.dataset}/splits.csv"
    return inputs


def statistics_inputs(w):
    """What the loss statistics read: the training inputs of the method they are named after."""
    return training_inputs(w, w.statistics)


def adaptation_inputs(w):
    inputs = training_inputs(w, w.trained)
    if statistics := SPECS[w.dataset][w.trained].statistics:
        inputs["statistics"] = f"results/{w.dataset}/adaptation/loss_statistics/{statistics}/{w.condition}.csv"
    return inputs


def query_features(w):
    if not METHODS[w.method]["losses"]:
        return f"results/{w.dataset}/features/pretrained-queries.h5"
    return f"results/{w.dataset}/features/{w.method}-queries.h5"


def validation_features(w):
    if not METHODS[w.method]["losses"]:
        return f"results/{w.dataset}/features/pretrained-queries.h5"  # every query, validation images included
    return f"results/{w.dataset}/features/{w.method}-validation.h5"


def made_of(dataset, method):
    """The files a method's numbers come from, each recording how it was made
    (adaptloc.provenance): its query features (the network and its device), matches and
    localization."""
    features = f"results/{dataset}/features/{method if METHODS[method]['losses'] else 'pretrained'}-queries.h5"
    return [features, f"results/{dataset}/matches/{method}-queries.h5", f"results/{dataset}/{method}/localization.h5"]


def main_models(w):
    """Each trained main method's model per target condition -> [method, condition]."""
    return {f"results/{w.dataset}/adaptation/{m}/{c}/model.pt": [m, c]
            for m in TRAINED for c in DATASETS[w.dataset]["target_conditions"]}


def report_made(w):
    """The files the main table's numbers come from."""
    return [path for m in MAIN_METHODS for path in made_of(w.dataset, m)]


TRAINED = trained(MAIN_METHODS)
# The adapted method shown beside the starting network in the qualitative figure.
SHOWN = "ours" if "ours" in TRAINED else (TRAINED[0] if TRAINED else None)


def benchmark_targets(dataset):
    """A benchmark's targets (`dev`, `hard`, `hard_test`): its report, every method at the
    training seeds and the online streams."""
    return report_targets([dataset]) + [f"results/{dataset}/seeds_comparisons.csv", f"results/{dataset}/online.csv"]


def report_targets(datasets):
    out = []
    for d in datasets:
        out += [f"results/{d}/recall.csv", f"results/{d}/comparisons.csv", f"results/{d}/validation.csv",
                f"results/{d}/report/recall.md", f"results/{d}/report/recall.png"]
        if SHOWN and "pretrained" in MAIN_METHODS:
            out += [f"results/{d}/report/training_curves.png", f"results/{d}/report/matches.png"]
    return out


def training_logs(w):
    """Each trained method's training log per target condition -> its label in the
    training curves: a dict param (canonical), so that reordering the methods reruns nothing."""
    return {f"results/{w.dataset}/adaptation/{m}/{c}/training_log.csv": f"{m}/{c}"
            for m in TRAINED for c in DATASETS[w.dataset]["target_conditions"]}


def sweep_inputs(w):
    """The recall.csv of each point of a sweep, with the columns it adds to the table."""
    d = DATASETS[w.dataset]
    points = sweep_points(w.sweep, MAIN_METHODS, config["sweeps"], config["training"][d["backbone"]]["seed"], d["split"]["n_train"])
    return [(f"results/{w.dataset}/{m}/recall.csv", columns) for m, columns in points]


def seed_models(w):
    """Each trained point of the seeds sweep's model per target condition -> [method, condition]."""
    d = DATASETS[w.dataset]
    points = sweep_points("seeds", MAIN_METHODS, config["sweeps"], config["training"][d["backbone"]]["seed"], d["split"]["n_train"])
    return {f"results/{w.dataset}/adaptation/{point}/{c}/model.pt": [columns["method"], c]
            for point, columns in points if "method" in columns for c in d["target_conditions"]}


def sweep_made(w):
    """The files a sweep's numbers come from: each point's chain (made_of)."""
    return [path for recall, _ in sweep_inputs(w) for path in made_of(w.dataset, Path(recall).parent.name)]


def sweep_columns(w):
    """Each point's recall.csv -> the columns it adds: a dict param (canonical), as
    training_logs; the table keeps the input's order."""
    return canonical(dict(sweep_inputs(w)))


def shard_files(pattern):
    """The shard files a gather reads (shards.smk): `pattern` with {shard} = 1-of-n ... n-of-n."""
    return lambda w: [pattern.format(shard=s, **w) for s in shard_names(SHARDS)]


def comparison_errors(w):
    """Method -> its errors.csv: the main methods, once each."""
    return {m: [f"results/{w.dataset}/{m}/errors.csv"] for m in MAIN_METHODS}


def seeds_comparison_errors(w):
    """Method -> its errors.csv at every seed of the seeds sweep (untrained methods once)."""
    d = DATASETS[w.dataset]
    points = sweep_points("seeds", MAIN_METHODS, config["sweeps"], config["training"][d["backbone"]]["seed"], d["split"]["n_train"])
    out = {}
    for point, columns in points:
        out.setdefault(columns.get("method", point), []).append(f"results/{w.dataset}/{point}/errors.csv")
    return out


def errors_made(w, errors):
    """The files the numbers of an errors dict come from (made_of each method's chain)."""
    return [path for paths in errors(w).values() for e in paths for path in made_of(w.dataset, Path(e).parent.name)]


def flat(errors):
    """The files of an errors dict, as an input list."""
    return lambda w: [path for paths in errors(w).values() for path in paths]


# Sorted methods: the pairs (a list param) do not follow the config's key order.
COMPARED = [list(p) for p in default_pairs(sorted(MAIN_METHODS))]


# Online adaptation -----------------------------------------------------------------------------


def stream_param(*keys):
    """The stream's options a rule reads (only those, so that changing one reruns only the
    rounds that depend on it): its name and start always, then `keys` of online.* or of
    the resolved stream (seed, labels, validation)."""

    def param(w):
        s = stream_of(w)
        own = dict(seed=s.seed, labels=s.labels, validation=s.validation, accept=s.accept, follows=s.follows, keep=s.keep,
                   order=order_file(ONLINE, w.dataset))
        # the control replays only few-shot pairs, never by share: the share does not rerun it
        unread = {"fewshot_share"} if s.accept == "none" else set()
        return canonical(dict(name=s.name, start=s.start,
                              **{k: own[k] if k in own else ONLINE[k] for k in keys if k not in unread}))

    return param


NAMES = ("rounds", "order_seed", "order")  # what a batch's queries depend on


def stream_of(w):
    """The resolved stream of a job; a keep rule that reads ground truth the dataset lacks
    is refused here, when the DAG is built (adaptloc.online.check_keep)."""
    s = STREAMS[w.dataset][w.stream]
    check_keep(s, w.dataset, scored(w.dataset))
    return s


def keep_judge(w):
    """The query chain's options for a keep that localizes the validation images
    (adaptloc.keep.Judge, less its files, which are inputs); None for `matches`."""
    if stream_of(w).keep == "matches":
        return None
    m, loc = config["matching"], config["localization"]
    return canonical(dict(num_pairs=loc["num_pairs"], matcher=m["method"], min_similarity=m["min_similarity"],
                          map_keypoints_only=m["map_keypoints_only"], max_keypoints=m["query_max_keypoints"],
                          ransac_max_error=loc["ransac_max_error"], min_inliers=ONLINE["min_inliers"],
                          agreement=ONLINE["agreement"]))


def keep_files(w):
    """The map and the retrieved pairs a keep rule that localizes reads (none for `matches`)."""
    if stream_of(w).keep == "matches":
        return {}
    return dict(judge_model=learned_map(w), judge_pairs=f"results/{w.dataset}/pairs/queries.txt")


def stream_models(w, before: int):
    """Each target condition's model after round `before` (0: the start method's; none
    when it is the pretrained network)."""
    s, conditions = STREAMS[w.dataset][w.stream], DATASETS[w.dataset]["target_conditions"]
    if before == 0:
        return [f"results/{w.dataset}/adaptation/{s.start}/{c}/model.pt" for c in conditions] if s.start_trained else []
    return [f"results/{w.dataset}/online/{w.stream}/round{before}/{c}/model.pt" for c in conditions]


def batch_models(w):
    """The networks a batch is localized with: round r's, those kept after round r − 1;
    'after', the final ones."""
    return stream_models(w, ONLINE["rounds"] if w.batch == "after" else int(w.batch.removeprefix("round")) - 1)


def previous_model(w):
    before = int(w.round) - 1
    if before == 0 and not STREAMS[w.dataset][w.stream].start_trained:
        return []
    return [m for m in stream_models(w, before) if f"/{w.condition}/" in m]


def followed_acceptance(w):
    """The acceptance of the stream this one follows, at the same round and condition
    (adaptloc.online: the oracle takes its accepted queries)."""
    s = STREAMS[w.dataset][w.stream]
    return [f"results/{w.dataset}/online/{s.follows}/round{w.round}/{w.condition}/acceptance.csv"] if s.follows else []


def followed_update(w):
    """The update of the stream this control follows, at the same round and condition:
    the control updates where it did (adaptloc.adaptation.train_round)."""
    s = STREAMS[w.dataset][w.stream]
    return [f"results/{w.dataset}/online/{s.follows}/round{w.round}/{w.condition}/model.pt"] if s.follows else []


def replayed_labels(w):
    """The pseudo-label correspondences of every round so far (replay)."""
    return [f"results/{w.dataset}/online/{w.stream}/round{r}/{w.condition}/correspondences.h5" for r in range(1, int(w.round) + 1)]


def fewshot_labels(w):
    """The few-shot correspondences, where the stream starts from a few-shot method."""
    return [f"results/{w.dataset}/correspondences/{w.condition}.h5"] if STREAMS[w.dataset][w.stream].start_trained else []


def fewshot_shots(w):
    """(shots, seed) of a start method trained on fewer shots (its updates replay only
    those), else None."""
    s = STREAMS[w.dataset][w.stream]
    spec = SPECS[w.dataset][s.start] if s.start_trained else None
    return [spec.shots, spec.training["shots_seed"]] if spec and spec.shots else None


def fewshot_split(w):
    return [f"results/{w.dataset}/splits.csv"] if fewshot_shots(w) else []


def stream_statistics(w):
    """The loss statistics of the stream's method ('auto' weights), for a stream from a
    few-shot method; a stream with no labelled image measures its own at its first update."""
    s = STREAMS[w.dataset][w.stream]
    statistics = SPECS[w.dataset][s.method].statistics
    if not (s.start_trained and statistics):
        return []
    return [f"results/{w.dataset}/adaptation/loss_statistics/{statistics}/{w.condition}.csv"]


def stream_rounds(w, name):
    """A file of every round and target condition of the stream, round by round."""
    conditions = DATASETS[w.dataset]["target_conditions"]
    return [f"results/{w.dataset}/online/{w.stream}/round{r}/{c}/{name}" for r in range(1, ONLINE["rounds"] + 1) for c in conditions]


def stream_family(name):
    """A stream's name without its seed suffix."""
    return name if name in ONLINE["streams"] else re.sub(r"-seed\d+$", "", name)


def online_runs(w):
    """Every run of online.csv: the streams at each seed, on arrival and after the stream,
    and the methods they start from at the same seeds."""
    d, runs, starts = w.dataset, [], {}
    for s in STREAMS[d].values():
        check_keep(s, d, scored(d))
        family = stream_family(s.name)
        base = f"results/{d}/online/{s.name}"
        runs.append(dict(label=family, scored="on arrival", seed=s.seed, recall=f"{base}/recall.csv", errors=f"{base}/errors.csv"))
        runs.append(dict(label=f"{family} after", scored="after the stream", seed=s.seed, recall=f"{base}/after/recall.csv",
                         errors=f"{base}/after/errors.csv"))
        start_family = ONLINE["streams"][family]["start"]
        starts[(start_family, s.seed if s.start_trained else None)] = s.start
    for (family, seed), method in starts.items():
        runs.append(dict(label=family, scored="start", seed=seed, recall=f"results/{d}/{method}/recall.csv",
                         errors=f"results/{d}/{method}/errors.csv"))
    # In one order whatever the config's (a list param): streams, then starts, by name and seed.
    return sorted(runs, key=lambda r: (r["scored"] == "start", r["label"], r["scored"], -1 if r["seed"] is None else r["seed"]))


def online_made(w):
    """The files the online table's numbers come from: every batch's features and
    localization, and the start methods' chains (made_of)."""
    out = []
    for s in STREAMS[w.dataset]:
        for batch in [*(f"round{r}" for r in range(1, ONLINE["rounds"] + 1)), "after"]:
            out += [f"results/{w.dataset}/online/{s}/{batch}/{f}" for f in ("features.h5", "localization.h5")]
    starts = sorted({Path(r["recall"]).parent.name for r in online_runs(w) if r["scored"] == "start"})
    return out + [path for method in starts for path in made_of(w.dataset, method)]


def online_pairs(w):
    """The dataset's streams against their start method (on arrival and after), the
    streams of the acceptance rule against the control (the same updates with no query
    accepted), the oracle against them, and the transductive ceiling against the oracle:
    the rungs of the ceiling ladder."""
    streams = {f: c for f, c in ONLINE["streams"].items() if f in {stream_family(s) for s in STREAMS[w.dataset]}}
    out = []
    for family, c in streams.items():
        out += [[family, c["start"]], [f"{family} after", c["start"]]]

    def kind(c):
        return "control" if c["accept"] == "none" else "ceiling" if c["accept"] == "all" else \
            "oracle" if c["labels"] == "ground_truth" else "estimated"

    by_kind = {}
    for family, c in streams.items():
        by_kind.setdefault((kind(c), c["start"]), []).append(family)
    for family, c in streams.items():
        below = {"estimated": "control", "oracle": "estimated", "ceiling": "oracle"}.get(kind(c))
        for other in by_kind.get((below, c["start"]), []):
            out.append([family, other])
            if kind(c) == "ceiling":
                out.append([f"{family} after", f"{other} after"])
    return sorted(out)  # a list param: in one order whatever the config's
