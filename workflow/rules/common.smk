# Helpers that name files; no logic beyond that.
import re
from pathlib import Path

from adaptloc import methods as method_options
from adaptloc.datasets.manifest import fingerprint
from adaptloc.io.colmap import has_model
from adaptloc.shards import shard_names
from adaptloc.sweeps import SWEEPS, normalize_methods, sweep_methods, sweep_points, trained

DATASETS = config["datasets"]
SHARDS = config["shards"]
SYNTHETIC_DATASETS = [d for d, c in DATASETS.items() if c["type"] == "synthetic"]
# What `snakemake` with no target builds: the embedded datasets, which need no download.
DEMO_DATASETS = SYNTHETIC_DATASETS[:1]
# The methods of the main table, then those the sweeps add (their own targets, not `all`).
MAIN_METHODS = normalize_methods(config["methods"])
METHODS = MAIN_METHODS | sweep_methods(MAIN_METHODS, config["sweeps"])
# Per dataset: every trained method resolved (adaptloc.methods.MethodSpec), and the loss
# statistics its 'auto' weights read: file name -> the options they are measured with.
SPECS = {d: method_options.method_specs(config["training"], c["backbone"], METHODS, c["split"]["seed"]) for d, c in DATASETS.items()}
STATISTICS = {d: method_options.statistics_specs(config["training"], c["backbone"], METHODS, c["split"]["seed"]) for d, c in DATASETS.items()}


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
    statistics="|".join(sorted({re.escape(g) for groups in STATISTICS.values() for g in groups})) or "no-statistics",


def dataset_params(wildcards):
    """What the adapter needs to load a dataset (its entry in config.yaml); a place of
    one's own (colmap) also the model of its reference poses and its cameras per folder."""
    c = DATASETS[wildcards.dataset]
    params = dict(name=wildcards.dataset, type=c["type"], root=c["root"], target_conditions=c["target_conditions"])
    if c["type"] == "colmap":
        params |= dict(model=place_model(wildcards.dataset), cameras=c["cameras"])
    return params


def place_model(dataset):
    """A colmap dataset's reference model: the user's reference_model/ where it holds one
    (decided when the DAG is built), else the one the mapping rule writes."""
    own = Path(DATASETS[dataset]["root"]) / "reference_model"
    return str(own) if has_model(own) else f"results/{dataset}/sfm/mapped"


def mapped_model(w):
    """The mapping rule's model, for the stages that load a colmap dataset without a model
    of its own (its references have poses only once it is mapped); nothing otherwise."""
    if DATASETS[w.dataset]["type"] != "colmap" or not place_model(w.dataset).startswith("results/"):
        return []
    return [place_model(w.dataset)]


def unposed_dataset_params(w):
    """The dataset before mapping: reference images with intrinsics from the config or EXIF."""
    return dataset_params(w) | dict(model=None)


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
    return config["backbones"][learned_backbone(w)]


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


TRAINED = trained(MAIN_METHODS)
# The adapted method shown beside the starting network in the qualitative figure.
SHOWN = "ours" if "ours" in TRAINED else (TRAINED[0] if TRAINED else None)


def report_targets(datasets):
    out = []
    for d in datasets:
        out += [f"results/{d}/recall.csv", f"results/{d}/validation.csv", f"results/{d}/report/recall.md", f"results/{d}/report/recall.png"]
        if SHOWN and "pretrained" in MAIN_METHODS:
            out += [f"results/{d}/report/training_curves.png", f"results/{d}/report/matches.png"]
    return out


def sweep_inputs(w):
    """The recall.csv of each point of a sweep, with the columns it adds to the table."""
    d = DATASETS[w.dataset]
    points = sweep_points(w.sweep, MAIN_METHODS, config["sweeps"], config["training"][d["backbone"]]["seed"], d["split"]["n_train"])
    return [(f"results/{w.dataset}/{m}/recall.csv", columns) for m, columns in points]
