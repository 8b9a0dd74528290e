"""The DAG as CI users run it: dry-runs, config validation, the pycolmap import order."""
import re
import subprocess

import pandas as pd
import pytest

from .fixtures import write_aachen_layout
from .workflow import PROJECT, SNAKEMAKE, snakemake, write_config



def test_dry_run_of_the_demo_with_the_project_config(tmp_path):
    r = snakemake(tmp_path, PROJECT / "config.yaml", "all")
    assert r.returncode == 0, r.stderr
    for rule in ("generate_demo", "split", "reference_features", "reference_pairs", "reference_matches", "sfm", "vocabulary",
                 "registration", "correspondences", "loss_statistics", "adapt", "localize", "evaluate", "recall_table"):
        assert f"rule {rule}:" in r.stdout + r.stderr


def test_the_hard_benchmark_is_the_photon_limited_night_at_two_scenes(tmp_path):
    """`hard` (development scene) and `hard_test` (test scene) each render and adapt on the
    photon-limited night only, with the training seeds and the online streams."""
    for target, dataset in (("hard", "hard"), ("hard_test", "hard_test")):
        r = snakemake(tmp_path, PROJECT / "config.yaml", target)
        assert r.returncode == 0, r.stderr
        out = r.stdout + r.stderr
        assert f"rule generate_{dataset}:" in out and f"results/{dataset}/seeds_comparisons.csv" in out
        assert f"results/{dataset}/online.csv" in out and "rule online_adapt:" in out
        assert re.findall(r"condition=(\w+)", out) and set(re.findall(r"condition=(\w+)", out)) == {"lowlight"}
        assert "results/demo/" not in out and "results/dev/" not in out


def test_sweeps_are_their_own_targets(tmp_path):
    """`all` trains the main table's methods only (finetune, ours); seeds.csv adds the two
    extra seeds of each; recipes.csv the paper's recipe; ablation.csv the four default loss
    combinations; online.csv the streams' rounds."""
    out = {}
    for target in ("all", "results/demo/seeds.csv", "results/demo/recipes.csv", "results/demo/ablation.csv",
                   "results/demo/online.csv"):
        r = snakemake(tmp_path, PROJECT / "config.yaml", target)
        assert r.returncode == 0, r.stderr
        out[target] = r.stdout + r.stderr
    assert out["all"].count("rule adapt:") == 2 and "rule online_" not in out["all"]
    assert out["results/demo/seeds.csv"].count("rule adapt:") == 6
    assert "trained=ours-seed2," in out["results/demo/seeds.csv"] and "trained=ours-seed0," not in out["results/demo/seeds.csv"]
    assert out["results/demo/recipes.csv"].count("rule adapt:") == 3 and "trained=paper," in out["results/demo/recipes.csv"]
    assert out["results/demo/ablation.csv"].count("rule adapt:") == 6
    assert "trained=corres+vw_coral+cd_sos," in out["results/demo/ablation.csv"]


def test_lint_finds_nothing_but_the_per_rule_environment(tmp_path):
    """`snakemake --lint`, with shards so that the shard and gather rules are linted too:
    the only finding is a conda environment or container per rule (the project installs
    one venv). Snakemake 9's command line ignores `--lint json`, so the text is parsed."""
    r = snakemake(tmp_path, PROJECT / "config.yaml", "--lint", "--config", "shards=3", dry_run=False)
    out = r.stdout + r.stderr
    findings = re.findall(r"^\s+\* (.+):$", out, flags=re.M)
    assert set(findings) == {"Specify a conda environment or container for each rule."}, out[-5000:]
    assert "Lints for snakefile" not in out, out[:3000]
    assert findings.count(findings[0]) == out.count("Lints for rule ") > 40  # every rule, gathers included


def test_dry_run_on_an_aachen_layout(tmp_path):
    write_aachen_layout(tmp_path / "datasets" / "aachen")
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"aachen": {"type": "aachen", "root": "datasets/aachen"}}})
    r = snakemake(tmp_path, cfg, "results/aachen/recall.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert "rule generate_" not in out  # a real dataset is placed by the user, never generated
    assert out.count("rule reference_features:") == 2  # xfeat and sift
    assert out.count("rule adapt:") == 2 and out.count("rule localize:") == 3  # finetune, ours; + pretrained


def test_a_keep_rule_that_needs_ground_truth_is_refused_before_any_job_where_there_is_none(tmp_path):
    """Aachen's night queries have no public poses: a stream judged by them is refused by
    name when the DAG is built; judged by its labels (keep: localization) it runs, its
    updates reading the map and the retrieved pairs."""
    write_aachen_layout(tmp_path / "datasets" / "aachen", with_gt=False)
    streams = {"online": {"start": "ours"}, "online-steps": {"start": "ours", "accept": "none", "follows": "online"}}

    def dry_run(keep):
        config = {"datasets": {"aachen": {"type": "aachen", "root": "datasets/aachen"}},
                  "online": {"seeds": [0], "streams": {n: dict(s, keep=keep) for n, s in streams.items()}}}
        return snakemake(tmp_path, write_config(tmp_path / "config.yaml", config), "results/aachen/online.csv")

    r = dry_run("ground_truth")
    assert r.returncode != 0 and not (tmp_path / "results").exists()
    assert "online stream online: keep: ground_truth" in r.stdout + r.stderr and "aachen has no ground truth" in r.stdout + r.stderr
    r = dry_run("localization")
    assert r.returncode == 0, r.stderr[-3000:]
    adapt = [block for block in (r.stdout + r.stderr).split("\n\n") if "rule online_adapt:" in block]
    assert adapt and all("results/aachen/sfm/xfeat" in b and "results/aachen/pairs/queries.txt" in b for b in adapt)


def test_missing_dataset_names_the_files_to_place(tmp_path):
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"aachen": {"type": "aachen", "root": "datasets/aachen"}}})
    r = snakemake(tmp_path, cfg, "results/aachen/splits.csv")
    assert r.returncode != 0
    assert "datasets/aachen/images_upright" in r.stdout + r.stderr


@pytest.mark.parametrize(
    "dataset, named",
    [
        ({"type": "aachen", "root": "x", "split": {"n_trian": 3}}, "'n_trian' was unexpected"),
        ({"type": "aachen", "root": "x", "split": {"n_train": "20"}}, "'20' is not of type 'integer'"),
        ({"type": "aachn", "root": "x"}, "'aachn' is not one of"),
        ({"type": "aachen", "rot": "x"}, "'rot' was unexpected"),
    ],
)
def test_bad_config_stops_before_any_job_and_names_the_key(tmp_path, dataset, named):
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"aachen": dataset}})
    r = snakemake(tmp_path, cfg, "all")
    assert r.returncode != 0
    assert named in r.stdout + r.stderr
    assert not (tmp_path / "results").exists()


def test_defaults_are_filled_in_and_reach_the_rules(tmp_path):
    write_aachen_layout(tmp_path / "datasets" / "aachen", n_night=40)
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"aachen": {"type": "aachen", "root": "datasets/aachen"}}})
    r = snakemake(tmp_path, cfg, "results/aachen/splits.csv", dry_run=False)
    assert r.returncode == 0, r.stderr
    split = pd.read_csv(tmp_path / "results" / "aachen" / "splits.csv")
    night = split[split.condition == "night"].split.value_counts().to_dict()
    assert night == {"train": 20, "val": 16, "test": 4}  # the schema's defaults, as the paper's split
    assert "split aachen/night" in (tmp_path / "results" / "aachen" / "logs" / "split.log").read_text()


def test_a_split_list_file_gives_the_roles_and_editing_it_redraws_the_split(tmp_path):
    write_aachen_layout(tmp_path / "datasets" / "aachen", n_night=5)
    listed = tmp_path / "few_shot.txt"
    listed.write_text("query/night/nexus5x/IMG_001.jpg train\nquery/night/nexus5x/IMG_004.jpg val\n")
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"aachen": {
        "type": "aachen", "root": "datasets/aachen", "split": {"file": "few_shot.txt"}}}})
    r = snakemake(tmp_path, cfg, "results/aachen/splits.csv", dry_run=False)
    assert r.returncode == 0, r.stderr
    split = pd.read_csv(tmp_path / "results" / "aachen" / "splits.csv").set_index("name").split
    assert split["query/night/nexus5x/IMG_001.jpg"] == "train" and split["query/night/nexus5x/IMG_004.jpg"] == "val"
    assert split.value_counts().to_dict() == {"test": 6, "train": 1, "val": 1}  # 3 other night + 3 day
    listed.write_text("query/night/nexus5x/IMG_002.jpg train\nquery/night/nexus5x/IMG_004.jpg val\n")
    r = snakemake(tmp_path, cfg, "results/aachen/splits.csv")
    assert r.returncode == 0 and "rule split:" in r.stdout + r.stderr, r.stderr


def test_a_script_run_by_snakemake_may_import_pycolmap_first_and_write_a_png(tmp_path):
    """pycolmap 4.1/4.2 imported before zlib abort at the first compression (docs/design.md, "Dependencies");
    the pin keeps this working, and this test catches a bad upgrade."""
    (tmp_path / "png.py").write_text(
        "import pycolmap\nimport matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
        "plt.plot([0, 1], [1, 0])\nplt.savefig(snakemake.output[0])\n"
    )
    (tmp_path / "Snakefile").write_text("rule png:\n    output: 'plot.png'\n    script: 'png.py'\n")
    cmd = [str(SNAKEMAKE), "--cores", "1", "-d", str(tmp_path), "-s", str(tmp_path / "Snakefile")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_online_rounds_are_jobs_and_the_zero_shot_stream_needs_no_sift(tmp_path):
    """Each round of each stream is its own jobs; a stream from the pretrained network reads
    no labelled image, so its DAG has no SIFT model and no registration."""
    r = snakemake(tmp_path, PROJECT / "config.yaml", "results/demo/online.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    # 4 streams (online, online-steps, online-zero, online-oracle) × 3 seeds × 4 rounds, each condition's update after each round.
    assert out.count("rule online_adapt:") == 48 and out.count("rule online_labels:") == 48
    assert out.count("rule online_localize:") == 60  # 4 rounds + after, per stream and seed
    assert "wildcards: dataset=demo, stream=online-zero-seed2, round=4, condition=night" in out
    r = snakemake(tmp_path, PROJECT / "config.yaml", "results/demo/online/online-zero/rounds.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert "rule online_adapt:" in out
    assert "rule registration:" not in out and "backbone=sift" not in out and "rule adapt:" not in out


def test_every_experiment_file_validates_and_the_ladder_names_every_rung():
    """An experiment's `streams` replaces the default streams (a merge keeps no default
    inside a given key): the ladder must name each rung itself, one start for all."""
    from adaptloc.config import CONFIG, load_config

    for path in sorted((PROJECT / "experiments").glob("*.yaml")):
        load_config(CONFIG, path)
    streams = load_config(CONFIG, PROJECT / "experiments" / "ladder.yaml")["online"]["streams"]
    rungs = {(c["accept"], c["labels"]) for c in streams.values()}
    assert rungs == {("none", "estimated"), ("rule", "estimated"), ("rule", "ground_truth"), ("all", "ground_truth")}
    assert {c["start"] for c in streams.values()} == {"ours"}
