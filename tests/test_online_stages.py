"""Properties of the online stages on the tiny DAG's real files (tiny_run): the acceptance
rule and the pseudo-labels read no ground truth, an update without gain keeps the network
it started from, a round that adds nothing trains nothing (the control always trains),
round r extracts with round r − 1's networks, and a stream order belongs to its dataset."""
from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pandas as pd
import pytest
import torch

from adaptloc.adaptation import train_round
from adaptloc.config import load_config
from adaptloc.correspondences import read_correspondences
from adaptloc.datasets import load_dataset
from adaptloc.geometry import Pose
from adaptloc.io.pairs import read_pairs
from adaptloc.methods import method_specs
from adaptloc.online import StreamError, accept_round, check_stream_order, label_targets, order_file
from adaptloc.pairs import pairs_by_query

from .workflow import TINY_CONFIG, snakemake

ROUND1 = "results/tiny/online/{stream}/round1"


@pytest.fixture(scope="module")
def streams(tiny_run):
    """The tiny run with round 1 of the zero-shot stream and both rounds of the oracle."""
    work, cfg = tiny_run
    targets = [f"{ROUND1.format(stream='online-zero')}/night/acceptance.csv",
               "results/tiny/online/online-oracle/round2/night/correspondences.h5"]
    r = snakemake(work, cfg, *targets, dry_run=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return work, load_config(TINY_CONFIG)


def tiny_dataset(work, config):
    c = config["datasets"]["tiny"]
    return load_dataset(name="tiny", type=c["type"], root=str(work / c["root"]), target_conditions=c["target_conditions"])


def moved_ground_truth(dataset, metres: float):
    """The same dataset with every query's true pose moved by `metres` along x."""
    for condition, views in dataset.queries.items():
        dataset.queries[condition] = [replace(v, pose=Pose(v.pose.R, v.pose.t + np.array([metres, 0, 0]))) for v in views]
    return dataset


def test_acceptance_and_pseudo_labels_read_no_ground_truth(streams):
    work, config = streams
    r = work / ROUND1.format(stream="online-zero")
    names = pd.read_csv(r / "night" / "acceptance.csv").name.tolist()
    pairs = pairs_by_query(read_pairs(work / "results/tiny/pairs/queries.txt"), config["localization"]["num_pairs"])
    online = config["online"]

    def run(dataset):
        rows = accept_round(dataset, names, "night", 1, pairs, r / "features.h5", r / "matches.h5", r / "poses.txt",
                            r / "localization.h5", work / "results/tiny/sfm/xfeat", min_inliers=online["min_inliers"],
                            half_min_inliers=online["half_min_inliers"], agreement=tuple(online["agreement"]),
                            ransac_max_error=config["localization"]["ransac_max_error"], pseudo_validation=0.5, seed=0)
        return rows, label_targets(dataset, rows, r / "poses.txt", "estimated")

    (rows, labels), (moved_rows, moved_labels) = run(tiny_dataset(work, config)), run(moved_ground_truth(tiny_dataset(work, config), 3.0))
    strip = [{k: v for k, v in asdict(a).items() if k not in ("error_m", "error_deg")} for a in rows]
    assert strip == [{k: v for k, v in asdict(a).items() if k not in ("error_m", "error_deg")} for a in moved_rows]
    assert [(n, role, p.qvec.tolist(), p.t.tolist()) for n, role, _, p in labels] == \
        [(n, role, p.qvec.tolist(), p.t.tolist()) for n, role, _, p in moved_labels]
    assert any(a.accepted for a in rows) and len(labels) == sum(a.accepted for a in rows)
    # Only the log's right/wrong count reads it: the error columns move with the ground truth.
    known = [(a, b) for a, b in zip(rows, moved_rows) if a.localized]
    assert known and all(a.error_m != b.error_m for a, b in known)


def test_the_oracles_labels_are_the_true_poses(streams):
    work, config = streams
    r = work / ROUND1.format(stream="online-zero")
    dataset = tiny_dataset(work, config)
    rows = [a for a in accept_round(dataset, pd.read_csv(r / "night" / "acceptance.csv").name.tolist(), "night", 1,
                                    pairs_by_query(read_pairs(work / "results/tiny/pairs/queries.txt"), 10), r / "features.h5",
                                    r / "matches.h5", r / "poses.txt", r / "localization.h5", work / "results/tiny/sfm/xfeat",
                                    min_inliers=4, half_min_inliers=4, agreement=(1e9, 180.0), ransac_max_error=12.0,
                                    pseudo_validation=0.0, seed=0, mode="all")]
    assert all(a.accepted for a in rows) and {a.reason for a in rows} == {"ceiling stream: every query is accepted"}
    labels = label_targets(dataset, rows, r / "poses.txt", "ground_truth")
    truth = {v.name: v.pose for v in dataset.queries["night"]}
    assert all(np.allclose(p.t, truth[n].t) for n, _, _, p in labels)
    dataset.queries["night"] = [replace(v, pose=None) for v in dataset.queries["night"]]
    with pytest.raises(StreamError, match="needs ground-truth poses"):
        label_targets(dataset, rows, r / "poses.txt", "ground_truth")


def _round(work, config, *, rounds, accept="rule", lr=None, followed=None):
    specs = method_specs(config["training"], "xfeat", config["methods"], config["datasets"]["tiny"]["split"]["seed"])
    method = specs["ours"] if lr is None else replace(specs["ours"], training=dict(specs["ours"].training, lr=lr))
    c = config["datasets"]["tiny"]
    out = work / "results" / "tiny" / "test-online-update"
    out.mkdir(exist_ok=True)
    model = train_round(dataset=dict(name="tiny", type=c["type"], root=str(work / c["root"]), target_conditions=["night"]),
                        backbone="xfeat", backbone_options=config["backbones"]["xfeat"], method=method, device="cpu", seed=0,
                        steps=3, accept=accept, previous=work / "results/tiny/adaptation/ours/night/model.pt", rounds=rounds,
                        fewshot=work / "results/tiny/correspondences/night.h5", fewshot_shots=None, split=None,
                        statistics=work / "results/tiny/adaptation/loss_statistics/ours/night.csv",
                        features=work / "results/tiny/features/xfeat-db.h5", model=out / "model.pt", log=out / "log.csv",
                        fewshot_share=config["online"]["fewshot_share"], followed=followed)
    return torch.load(model, weights_only=True)


def _same_weights(a: dict, path) -> bool:
    b = torch.load(path, weights_only=True)["state_dict"]
    return all(torch.equal(a["state_dict"][k], b[k]) for k in b)


def test_an_update_without_gain_keeps_step_0_and_a_round_adding_nothing_trains_nothing(streams):
    work, config = streams
    start = work / "results/tiny/adaptation/ours/night/model.pt"
    oracle = work / "results/tiny/online/online-oracle"
    added = oracle / "round1/night/correspondences.h5"
    empty = next(p for p in (oracle / "round2/night/correspondences.h5", oracle / "round1/night/correspondences.h5")
                 if not read_correspondences(p))
    assert read_correspondences(added), "the oracle's round 1 accepted no query: nothing to train on"
    # lr ~0: no step changes the validation matches, so the checkpoint is step 0, the start's weights.
    kept = _round(work, config, rounds=[added], lr=1e-30)
    assert kept["trained"] and kept["step"] == 0 and _same_weights(kept, start)
    # This round added no labelled image: nothing trains, the start is re-saved and says why.
    nothing = _round(work, config, rounds=[empty])
    assert not nothing["trained"] and nothing["reason"] == "this round added no labelled image" and _same_weights(nothing, start)
    # The control trains every round on the few-shot images, with the method's own weights.
    control = _round(work, config, rounds=[empty], accept="none")
    assert control["trained"] and control["accept"] == "none" and set(control["weights"]) == set(config["methods"]["ours"]["losses"])
    # A control that follows a stream updates in that stream's rounds only: the same number of updates.
    skipped = _round(work, config, rounds=[empty], accept="none", followed=("online", False))
    assert not skipped["trained"] and skipped["reason"].startswith("online, which this control follows, did not update")
    assert _same_weights(skipped, start)
    # The control reads whether the stream updated from that stream's checkpoint of the round.
    from adaptloc.stages import followed_updated

    written = work / "results" / "tiny" / "test-online-update" / "model.pt"
    assert followed_updated({"follows": "online"}, written) == ("online", False)  # `skipped`'s
    assert _round(work, config, rounds=[empty], accept="none", followed=("online", True))["trained"]
    assert followed_updated({"follows": "online"}, written) == ("online", True)
    assert followed_updated({"follows": "online"}, None) is None


def test_the_oracle_accepts_the_queries_online_accepted(streams):
    """A stream that follows another takes its accepted queries round by round, whatever
    its own poses say."""
    work, config = streams
    r = work / ROUND1.format(stream="online-zero")
    dataset = tiny_dataset(work, config)
    names = pd.read_csv(r / "night" / "acceptance.csv").name.tolist()
    chosen = set(names[::2])
    rows = accept_round(dataset, names, "night", 1, pairs_by_query(read_pairs(work / "results/tiny/pairs/queries.txt"), 10),
                        r / "features.h5", r / "matches.h5", r / "poses.txt", r / "localization.h5",
                        work / "results/tiny/sfm/xfeat", min_inliers=10**6, half_min_inliers=4, agreement=(0.5, 5.0),
                        ransac_max_error=12.0, pseudo_validation=0.0, seed=0, followed=("online", chosen))
    assert {a.name for a in rows if a.accepted} == chosen
    assert {a.reason for a in rows} == {"accepted by online (followed)", "not accepted by online (followed)"}


def test_round_r_extracts_with_the_networks_of_round_r_minus_1(tmp_path):
    """The dry-run DAG: round 2's features read round 1's networks, round 1's the start's."""
    from .workflow import tiny_config, write_config

    cfg = write_config(tmp_path / "config.yaml", tiny_config())
    r = snakemake(tmp_path, cfg, "results/tiny/online/online-oracle/round2/features.h5", "--forceall")
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout
    jobs = out.split("rule online_features:")[1:]
    inputs = {job.split("wildcards: ")[1].split("\n")[0]: job.split("input: ")[1].split("\n")[0] for job in jobs}
    assert "results/tiny/online/online-oracle/round1/night/model.pt" in inputs["dataset=tiny, stream=online-oracle, batch=round2"]
    assert "results/tiny/adaptation/ours/night/model.pt" in inputs["dataset=tiny, stream=online-oracle, batch=round1"]


def test_a_stream_order_belongs_to_its_dataset(tmp_path):
    """online.order maps datasets to files: a dataset not named takes the seeded order, and
    another dataset's file is not checked against its split."""
    split = pd.DataFrame(dict(name=[f"night/q{i}.png" for i in range(4)], condition="night", split="test"))
    split.to_csv(tmp_path / "splits.csv", index=False)
    order = tmp_path / "order.txt"
    order.write_text("\n".join(split.name[::-1]) + "\n")
    online = dict(rounds=2, order_seed=0, order={"demo": str(order)})
    assert order_file(online, "demo") == str(order) and order_file(online, "aachen") is None
    check_stream_order(online, "demo", ["night"], tmp_path / "splits.csv")
    check_stream_order(online, "aachen", ["night"], tmp_path / "splits.csv")  # its own (seeded) order: nothing to check
    order.write_text("night/q0.png\nnight/nope.png\n")
    with pytest.raises(StreamError, match="no query of the dataset"):
        check_stream_order(online, "demo", ["night"], tmp_path / "splits.csv")


def test_a_stream_that_accepts_nothing_says_so_and_equals_its_start(tiny_run, tmp_path):
    """No query passes (online.min_inliers out of reach): no round trains, the round table
    says why, the log says the stream is its start, and every test query relocalized
    "after the stream" gets exactly the start's pose."""
    import shutil

    from .workflow import tiny_config, write_config

    work, _ = tiny_run
    config = tiny_config()
    config["online"] = dict(config["online"], min_inliers=10**6, streams={"online-none": {"start": "ours"}})
    cfg = write_config(tmp_path / "none.yaml", config)
    r = snakemake(work, cfg, "results/tiny/online/online-none/rounds.csv", "results/tiny/online/online-none/after/poses.txt",
                  dry_run=False)
    try:
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        rounds = pd.read_csv(work / "results/tiny/online/online-none/rounds.csv")
        assert (rounds.accepted == 0).all() and set(rounds["update"]) == {"none: this round added no labelled image"}
        log = (work / "results/tiny/logs/online-online-none-rounds.log").read_text()
        assert "accepted no query in any round: its poses are the starting network's (ours)" in log
        after = sorted((work / "results/tiny/online/online-none/after/poses.txt").read_text().splitlines())
        start = sorted((work / "results/tiny/ours/poses.txt").read_text().splitlines())
        assert after == start  # the same poses, byte for byte
    finally:
        shutil.rmtree(work / "results/tiny/online/online-none", ignore_errors=True)


def test_a_stream_whose_start_is_not_adapted_on_a_condition_validates_on_held_out_accepted_images(streams, tmp_path):
    """Where the start kept the starting network (its few-shot images registered too few),
    it has no validation image there: a share of the accepted images validates instead."""
    from adaptloc import stages
    from adaptloc.correspondences import write_correspondences
    from adaptloc.adaptation import read_statistics, write_statistics

    work, config = streams
    r = work / ROUND1.format(stream="online-zero")
    c = config["datasets"]["tiny"]
    online = config["online"]
    fewshot = write_correspondences([], [], tmp_path / "night.h5", attrs=dict(not_adapted="2 of 20 registered"))
    stream = dict(name="online", start="ours", seed=0, labels="estimated", validation="fewshot", accept="rule",
                  follows=None, rounds=online["rounds"], order_seed=online["order_seed"], order=None,
                  min_inliers=4, half_min_inliers=4, agreement=[1e9, 180.0], pseudo_validation=0.5)
    stages.online_labels(dataset=dict(name="tiny", type=c["type"], root=str(work / c["root"]), target_conditions=["night"]),
                         condition="night", split=work / "results/tiny/splits.csv", stream=stream, round=1,
                         features=r / "features.h5", matches=r / "matches.h5", pairs=work / "results/tiny/pairs/queries.txt",
                         poses=r / "poses.txt", localization=r / "localization.h5", model=work / "results/tiny/sfm/xfeat",
                         db=work / "results/tiny/features/xfeat-db.h5", vocabulary=work / "results/tiny/vocabulary/xfeat.h5",
                         num_pairs=10, ransac_max_error=12.0, options=config["correspondences"], followed=None,
                         fewshot=fewshot, acceptance=tmp_path / "acceptance.csv", correspondences=tmp_path / "labels.h5")
    roles = pd.read_csv(tmp_path / "acceptance.csv", keep_default_na=False).role
    assert set(roles) - {""} == {"train", "val"}, roles.tolist()
    assert read_statistics(write_statistics({}, tmp_path / "statistics.csv")) == {}  # a condition not adapted


def test_the_keep_rule_rolls_back_an_update_that_localizes_the_validation_images_worse(tiny_run, tmp_path):
    """keep: localization localizes the validation images with both networks against their
    labels: an update that breaks localization is rolled back to the previous network's
    weights (and says so), one that mends it is kept; keep: ground_truth judges by the true
    poses instead (moved 100 m away: nothing agrees, so the same update is rolled back)."""
    from adaptloc.adaptation import keep_or_roll_back
    from adaptloc.backbones import build_backbone
    from adaptloc.correspondences import read_target_poses
    from adaptloc.keep import Judge
    from adaptloc.training import load_trainable, save_trainable, trainable_state

    work, _ = tiny_run
    config = load_config(TINY_CONFIG)
    options = config["backbones"]["xfeat"]
    fewshot = work / "results/tiny/correspondences/night.h5"
    names = sorted(read_target_poses(fewshot, split="val"))
    net = build_backbone("xfeat", options, "cpu")
    load_trainable(net, work / "results/tiny/adaptation/ours/night/model.pt")
    good = trainable_state(net)
    g = torch.Generator().manual_seed(0)
    weights = {k for k, _ in net.trainable_module().named_parameters()}  # not the batch-norm statistics
    broken = {k: v + v.std() * torch.randn(v.shape, generator=g) if k in weights else v for k, v in good.items()}
    judge = Judge(model=work / "results/tiny/sfm/xfeat", db=work / "results/tiny/features/xfeat-db.h5",
                  pairs=work / "results/tiny/pairs/queries.txt", num_pairs=config["localization"]["num_pairs"],
                  matcher="mnn", min_similarity=None, map_keypoints_only=False, max_keypoints=None,
                  ransac_max_error=config["localization"]["ransac_max_error"], min_inliers=8,
                  agreement=(3.0, 5.0))  # the 320×240 images localize their validation image 2 m from its label
    dataset = tiny_dataset(work, config)

    def judged(previous, update, keep="localization", ds=dataset):
        model = tmp_path / "model.pt"
        save_trainable(model, net.name, update, dict(step=3, trained=True, reason=None))
        keep_or_roll_back(net, previous, ds, names, keep, judge, [fewshot], options["max_keypoints"], model)
        return torch.load(model, weights_only=True)

    worse = judged(good, broken)
    assert not worse["kept"] and worse["step"] == 0 and worse["rolled_back_step"] == 3
    assert worse["reason"] == "rolled back by keep: localization"
    assert worse["keep_scores"]["previous"]["agreeing"] == len(names) > worse["keep_scores"]["update"]["agreeing"]
    assert _same_weights({"state_dict": good}, tmp_path / "model.pt")
    from adaptloc.online import update_label

    assert update_label(worse).startswith("rolled back (rolled back by keep: localization): step 3 localizes 0 of")
    better = judged(broken, good)
    assert better["kept"] and better["step"] == 3 and _same_weights({"state_dict": good}, tmp_path / "model.pt")
    assert update_label(better) == "trained"
    far = judged(broken, good, keep="ground_truth", ds=moved_ground_truth(tiny_dataset(work, config), 100.0))
    assert not far["kept"] and far["keep_scores"]["update"]["agreeing"] == 0
    with pytest.raises(ValueError, match="keep: ground_truth needs the true pose of every validation image"):
        ds = tiny_dataset(work, config)
        ds.queries["night"] = [replace(v, pose=None) for v in ds.queries["night"]]
        judged(broken, good, keep="ground_truth", ds=ds)
