"""The real DAG through Snakemake on the tiny synthetic preset: recall.csv for every method
and condition, and a loss-weight change reruns only that method's chain."""
import h5py
import pandas as pd
import pytest
import yaml

from .workflow import snakemake, tiny_config, write_config

METHODS = tiny_config()["methods"]


@pytest.fixture
def run(tiny_run):
    return tiny_run


def test_recall_table_has_every_method_and_condition(run):
    work, _ = run
    recall = pd.read_csv(work / "results" / "tiny" / "recall.csv")
    assert list(recall.columns) == ["method", "condition", "threshold_m", "threshold_deg", "recall", "n_queries"]
    assert set(recall.method) == set(METHODS) and set(recall.condition) == {"day", "night"}
    assert len(recall) == len(METHODS) * 2 * 3
    assert recall.recall.between(0, 100).all()
    assert (recall[recall.condition == "night"].n_queries == 3).all()  # 12 night − 6 train − 3 val
    for method in METHODS:
        poses = (work / "results" / "tiny" / method / "poses.txt").read_text().split("\n")
        assert all(len(line.split()) == 8 for line in poses if line)
    for figure in ("recall.md", "recall.png", "training_curves.png", "matches.png"):
        assert (work / "results" / "tiny" / "report" / figure).stat().st_size > 0


def test_comparisons_pair_every_method_with_the_pretrained_network(run):
    work, _ = run
    table = pd.read_csv(work / "results" / "tiny" / "comparisons.csv")
    trained = [m for m, c in METHODS.items() if c.get("losses")]
    pairs = set(zip(table.method, table.baseline))
    assert {(m, "pretrained") for m in trained} <= pairs
    assert (table.gained + table.lost <= table.n_queries).all() and table.p_value.between(0, 1).all()
    assert (table.ci_low <= table.difference).all() and (table.difference <= table.ci_high).all()
    assert "Paired differences" in (work / "results" / "tiny" / "report" / "recall.md").read_text()


def test_intermediate_files_say_what_made_them(run):
    work, _ = run
    with h5py.File(work / "results" / "tiny" / "features" / "xfeat-db.h5", "r") as f:
        assert f.attrs["stage"] == "features" and f.attrs["backbone"] == "xfeat"
    with h5py.File(work / "results" / "tiny" / "registration" / "night.h5", "r") as f:
        assert f.attrs["stage"] == "registration"
    log = pd.read_csv(work / "results" / "tiny" / "adaptation" / "ours" / "night" / "training_log.csv")
    assert {"corres", "vw_coral", "cd_sos", "softmatch", "total"} <= set(log.columns)
    assert log.step.max() == 6


def test_a_second_run_has_nothing_to_do(run):
    """The synthetic dataset's manifests have a constant fingerprint (the dataset is the
    generate rule's output): a second `snakemake` after a fresh run reruns nothing."""
    work, cfg = run
    r = snakemake(work, cfg, "all")
    assert r.returncode == 0, r.stderr
    assert "Nothing to be done" in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]


def test_changing_one_weight_reruns_only_that_methods_chain(run):
    work, cfg = run
    config = yaml.safe_load(cfg.read_text())
    config["methods"]["finetune"]["losses"]["corres"] = 0.5
    changed = write_config(work / "changed.yaml", config)
    r = snakemake(work, changed, "all", "--quiet", "rules")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    jobs = {line.split()[0]: int(line.split()[1]) for line in out.splitlines() if len(line.split()) == 2 and line.split()[1].isdigit()}
    assert jobs.pop("total") == sum(jobs.values())
    assert jobs == {"adapt": 1, "adapted_query_features": 1, "query_matches": 1, "localize": 1, "evaluate": 1,
                    "adapted_validation_features": 1, "validation_matches": 1, "localize_validation": 1, "evaluate_validation": 1,
                    "recall_table": 1, "comparisons": 1, "validation_table": 1, "report_recall": 1, "report_training": 1,
                    "all": 1}


def test_shots_sweep_trains_on_the_subset_and_reuses_the_main_runs(run):
    work, cfg = run
    r = snakemake(work, cfg, "results/tiny/shots.csv", dry_run=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = r.stdout + r.stderr
    assert "rule adapt:" in out and "wildcards: dataset=tiny, trained=ours-shots4, condition=night" in out
    assert "trained=ours," not in out  # the 6-shot point is the main run, not retrained
    shots = pd.read_csv(work / "results" / "tiny" / "shots.csv")
    assert list(dict.fromkeys(zip(shots.method, shots.shots))) == [("pretrained", 0), ("ours", 4), ("ours", 6)]
    log = (work / "results" / "tiny" / "logs" / "adapt-ours-shots4-night.log").read_text()
    assert "4 shots:" in log
    assert (work / "results" / "tiny" / "adaptation" / "loss_statistics" / "ours-shots4" / "night.csv").exists()


def test_a_config_with_its_keys_reversed_reruns_nothing(run):
    """Every mapping of the config in reversed key order (lists keep theirs: their order
    means something) reruns no job: the rules pass dict params in one canonical form."""
    work, cfg = run
    r = snakemake(work, cfg, "results/tiny/shots.csv", dry_run=False)  # a no-op after the shots test
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]

    def reverse(value):
        if isinstance(value, dict):
            return {k: reverse(value[k]) for k in reversed(list(value))}
        return [reverse(v) for v in value] if isinstance(value, list) else value

    config = yaml.safe_load(cfg.read_text())
    reversed_config = work / "reversed.yaml"
    reversed_config.write_text(yaml.safe_dump(reverse(config), sort_keys=False))
    assert list(yaml.safe_load(reversed_config.read_text())["methods"]) == list(reversed(list(config["methods"])))
    r = snakemake(work, reversed_config, "all", "results/tiny/shots.csv")
    assert r.returncode == 0, r.stderr
    assert "Nothing to be done" in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]


def test_map_points_lie_on_the_rendered_surfaces(run):
    """The localization map's 3D points against the generator's exact depth (which the
    pipeline itself never reads), in every image that observes them. Keypoints sit on
    edges, so a point counts as on the surface seen within one pixel of its keypoint."""
    import numpy as np
    import pycolmap

    work, _ = run
    root = work / "datasets" / "tiny"
    rec = pycolmap.Reconstruction(str(work / "results" / "tiny" / "sfm" / "xfeat"))
    assert rec.compute_mean_reprojection_error() < 1.5
    errors = []
    for image in rec.images.values():
        depth = np.load(root / "depth" / (image.name.rsplit(".", 1)[0] + ".npy"))
        cfw = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        for p2d in image.points2D:
            if not p2d.has_point3D():
                continue
            z = (cfw * rec.points3D[p2d.point3D_id].xyz)[2]
            u, v = np.round(p2d.xy - 0.5).astype(int)
            if 1 <= v < depth.shape[0] - 1 and 1 <= u < depth.shape[1] - 1 and depth[v, u] > 0:
                around = depth[v - 1 : v + 2, u - 1 : u + 2]
                errors.append(np.min(np.abs(z - around)) / depth[v, u])
    assert len(errors) > 1000
    # Relative depth error: 1.2 % here at 320×240 (f = 251 px); 0.25 % (4.4 cm) on the
    # 640×480 demo preset.
    assert np.median(errors) < 0.02


def test_sharded_stages_write_the_same_bytes(run, tmp_path):
    """Extraction, matching and localization in 3 shards each (one file of each sharded
    rule), gathered: the same files as one job per stage (the localization log up to its
    timings)."""
    import shutil

    import numpy as np

    work, cfg = run
    sharded = tmp_path / "sharded"
    shutil.copytree(work, sharded, symlinks=True)
    results = sharded / "results" / "tiny"
    # One file of each sharded rule (the others run the same rule on other inputs).
    targets = ["features/xfeat-db.h5", "features/pretrained-queries.h5", "features/finetune-queries.h5", "matches/xfeat-db.h5",
               "matches/sift-registration.h5", "matches/pretrained-queries.h5", "pretrained/poses.txt", "pretrained/localization.h5"]
    for t in targets:
        (results / t).unlink()
    config = yaml.safe_load(cfg.read_text()) | {"shards": 3}
    r = snakemake(sharded, write_config(sharded / "sharded.yaml", config), *[f"results/tiny/{t}" for t in targets],
                  "--rerun-triggers", "mtime", dry_run=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    log = r.stdout + r.stderr
    assert "gather_query_matches" in log and "localize_shard" in log and "reference_features_shard" in log
    assert not list(results.glob("shards/**/*.h5")), "shard files are temporary"
    for t in targets[:-1]:
        assert (results / t).read_bytes() == (work / "results" / "tiny" / t).read_bytes(), t

    def datasets(path):
        out = {}
        with h5py.File(path) as f:
            f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
            return out, dict(f.attrs)

    (sharded_log, sharded_attrs), (log, attrs) = datasets(results / targets[-1]), datasets(work / "results" / "tiny" / targets[-1])
    assert sharded_attrs == attrs and list(sharded_log) == list(log) and log
    for key, value in log.items():
        if not key.endswith("/seconds"):
            assert np.array_equal(sharded_log[key], value), key


def test_online_streams_score_on_arrival_and_rerun_from_the_round_an_option_changes(run):
    work, cfg = run
    r = snakemake(work, cfg, "results/tiny/online.csv", dry_run=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    results = work / "results" / "tiny"
    online = pd.read_csv(results / "online.csv")
    streams = ("online-zero", "online-oracle", "online-steps")
    assert {*streams, *(f"{s} after" for s in streams), "pretrained", "ours"} == set(online.method)
    arrival = online[online.scored == "on arrival"]
    assert set(arrival.condition) == {"night"} and (arrival.n_queries == 3).all()
    assert set(online[online.scored == "after the stream"].condition) == {"day", "night"}
    for stream in streams:
        rounds = pd.read_csv(results / "online" / stream / "rounds.csv")
        assert list(rounds["round"]) == [1, 2] and list(rounds.queries) == [2, 1]
        assert (rounds.accepted <= rounds.localized).all()
        # A round that accepted nothing trained nothing (and says why); the control trains every round.
        trained = rounds["update"] == "trained"  # (rounds.update is DataFrame.update)
        assert (~trained | (rounds.accepted > 0)).all() if stream != "online-steps" else trained.all(), rounds
        assert rounds["update"][~trained].str.startswith("none: ").all(), rounds
        poses = (results / "online" / stream / "poses.txt").read_text().split("\n")
        assert len([line for line in poses if line]) <= 3
    assert (pd.read_csv(results / "online" / "online-steps" / "rounds.csv").accepted == 0).all()
    # Round 1 localizes with the start method's network: its poses are the start's, query for query.
    for stream, start in (("online-zero", "pretrained"), ("online-oracle", "ours"), ("online-steps", "ours")):
        first = (results / "online" / stream / "round1" / "poses.txt").read_text().splitlines()
        own = {line.split()[0]: line for line in (results / start / "poses.txt").read_text().splitlines()}
        assert first and all(own[line.split()[0]] == line for line in first), stream
    acceptance = pd.read_csv(results / "online" / "online-zero" / "round1" / "night" / "acceptance.csv")
    assert set(acceptance.role.dropna()) <= {"train", "val"}
    assert "Paired differences" in (results / "report" / "online.md").read_text()
    # Each stream against its start (the ladder's rungs need a control and an estimated stream of one start).
    compared = set(map(tuple, pd.read_csv(results / "online_comparisons.csv")[["method", "baseline"]].values))
    starts = {"online-zero": "pretrained", "online-oracle": "ours", "online-steps": "ours"}
    assert compared == {(s, b) for s, b in starts.items()} | {(f"{s} after", b) for s, b in starts.items()}

    config = yaml.safe_load(cfg.read_text())
    config["online"]["steps"] = 5
    changed = write_config(work / "online-steps.yaml", config)
    r = snakemake(work, changed, "results/tiny/online.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert out.count("rule online_adapt:") == 6  # both rounds of the three streams
    assert "batch=round1" not in out and "round=1, condition=night" in out  # round 1's queries are not localized again
    assert "rule adapt:" not in out and "rule query_matches:" not in out  # nothing upstream


def test_a_place_with_its_colmap_model_localizes_as_the_aachen_adapter(run):
    """The tiny scene laid out as a place of one's own (dataset type colmap): its COLMAP
    model as reference_model/, the night photos in night/ with one camera per folder and
    a ground-truth file, the aachen path's few-shot images in a split file. The pretrained
    network must give the same night poses and recall as through the synthetic (Aachen
    v1.1 layout) adapter: the two paths read the same poses, images and cameras."""
    from adaptloc.geometry import pose_errors
    from adaptloc.io.poses import read_poses, write_poses

    work, cfg = run
    tiny = work / "datasets" / "tiny"
    place = work / "datasets" / "tinyplace"
    (place / "reference").mkdir(parents=True)
    (place / "ground_truth").mkdir()
    # Model image names are db/…, so reference/db/ is the database folder.
    (place / "reference" / "db").symlink_to(tiny / "images_upright" / "db")
    (place / "reference_model").symlink_to(tiny / "3D-models" / "aachen_v_1_1")
    (place / "night").symlink_to(tiny / "images_upright" / "query" / "night")
    lines = (tiny / "queries" / "night_time_queries_with_intrinsics.txt").read_text().split("\n")
    cameras = {tuple(line.split()[1:]) for line in lines if line.strip()}
    assert len(cameras) == 1  # one camera for the folder
    folders = {line.split()[0].rsplit("/", 1)[0] for line in lines if line.strip()}
    assert folders == {"query/night/synthphone"}
    truth = read_poses(tiny / "ground_truth" / "night.txt")
    write_poses({f"synthphone/{n}": p for n, p in truth.items()}, place / "ground_truth" / "night.txt")
    split = pd.read_csv(work / "results" / "tiny" / "splits.csv")
    few = split[(split.condition == "night") & split.split.isin(["train", "val"])]
    (work / "tinyplace-split.txt").write_text("".join(f"{n.removeprefix('query/')} {s}\n" for n, s in zip(few.name, few.split)))

    config = yaml.safe_load(cfg.read_text())
    config["datasets"]["tinyplace"] = dict(
        type="colmap", root="datasets/tinyplace", target_conditions=["night"], reference_model_in_metres=True,
        split=dict(config["datasets"]["tiny"]["split"], file="tinyplace-split.txt"),
        cameras={"night/synthphone": " ".join(cameras.pop())})
    both = write_config(work / "with-place.yaml", config)
    r = snakemake(work, both, "results/tinyplace/pretrained/recall.csv", dry_run=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]

    place_split = pd.read_csv(work / "results" / "tinyplace" / "splits.csv")
    test = split[(split.condition == "night") & (split.split == "test")].name.str.removeprefix("query/")
    assert sorted(place_split[place_split.split == "test"].name) == sorted(test)
    recall = {d: pd.read_csv(work / "results" / d / "pretrained" / "recall.csv") for d in ("tiny", "tinyplace")}
    night = {d: r[r.condition == "night"].set_index("threshold_m").recall for d, r in recall.items()}
    assert night["tiny"].equals(night["tinyplace"]), night
    ours = read_poses(work / "results" / "tinyplace" / "pretrained" / "poses.txt")
    theirs = read_poses(work / "results" / "tiny" / "pretrained" / "poses.txt")
    assert len(test) and all(f"synthphone/{n.rsplit('/', 1)[1]}" in ours for n in test)
    for n in test:
        n = n.rsplit("/", 1)[1]
        dt, dr = pose_errors(ours[f"synthphone/{n}"], theirs[n])
        assert dt < 1e-6 and dr < 1e-3, (n, dt, dr)  # the same poses (measured: identical to print precision)
