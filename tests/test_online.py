"""Online adaptation from the query stream (adaptloc.online): the stream's order and
rounds, the acceptance rule, pseudo-validation roles and the streams the config gives."""
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from adaptloc.camera import Camera
from adaptloc.correspondences import project
from adaptloc.geometry import Pose, qvec_to_rotmat
from adaptloc.localization import MapIndex
from adaptloc.online import (StreamError, accept, check_order_names, pseudo_role, resolve_streams, round_names,
                             rounds_of, split_halves, stream_order, stream_queries)
from adaptloc.sweeps import normalize_methods, sweep_methods

CAMERA = Camera("SIMPLE_PINHOLE", 640, 480, (500.0, 320.0, 240.0))


def split_table(n_test=10):
    rows = [(f"night/q{i:02d}.png", "night", "test") for i in range(n_test)]
    rows += [(f"night/t{i}.png", "night", "train") for i in range(3)] + [("day/d0.png", "day", "test")]
    return pd.DataFrame(rows, columns=["name", "condition", "split"])


def test_the_order_is_seeded_and_keyed_by_name():
    names = [f"q{i}" for i in range(20)]
    order = stream_order(names, "night", 0)
    assert sorted(order) == sorted(names) and order != names
    assert stream_order(names[::-1], "night", 0) == order  # not the list's order
    assert stream_order(names, "night", 1) != order
    # An image's place relative to the others does not depend on which others are there.
    assert [n for n in stream_order(names[:10], "night", 0)] == [n for n in order if n in names[:10]]


def test_rounds_partition_the_stream():
    chunks = rounds_of(list(range(10)), 4)
    assert [len(c) for c in chunks] == [3, 3, 2, 2]
    assert sum(chunks, []) == list(range(10))
    with pytest.raises(StreamError, match="exceeds the 3 queries"):
        rounds_of([1, 2, 3], 4)
    with pytest.raises(StreamError, match="at least 1"):
        rounds_of([1, 2, 3], 0)


def test_round_names_and_after():
    split = split_table()
    r1 = round_names(split, ["night"], 2, 0, None, "round1")
    r2 = round_names(split, ["night"], 2, 0, None, "round2")
    assert set(r1) == {"night"} and len(r1["night"]) == len(r2["night"]) == 5
    assert not set(r1["night"]) & set(r2["night"])
    assert all(n.startswith("night/q") for n in r1["night"] + r2["night"])  # test queries only
    after = round_names(split, ["night"], 2, 0, None, "after")
    assert after == {"night": [f"night/q{i:02d}.png" for i in range(10)], "day": ["day/d0.png"]}


def test_a_given_order_must_be_the_test_queries():
    split = split_table(4)
    order = [f"night/q{i:02d}.png" for i in (3, 1, 0, 2)]
    assert stream_queries(split, "night", 2, 0, order) == [order[:2], order[2:]]
    with pytest.raises(StreamError, match="night/t0.png"):
        stream_queries(split, "night", 2, 0, order[:3] + ["night/t0.png"])
    with pytest.raises(StreamError, match="leaves out test queries \\(night/q02.png"):
        stream_queries(split, "night", 2, 0, order[:3])
    with pytest.raises(StreamError, match="night/nope.png"):
        check_order_names(order + ["night/nope.png"], set(split.name), "order.txt")


def scene(n_points=400, seed=0):
    """A camera looking at points 5-15 m ahead, one reference image observing them all."""
    rng = np.random.default_rng(seed)
    xyz = np.c_[rng.uniform(-6, 6, n_points), rng.uniform(-4, 4, n_points), rng.uniform(5, 15, n_points)]
    angle = 0.1
    pose = Pose(qvec_to_rotmat([np.cos(angle / 2), 0, np.sin(angle / 2), 0]), [0.3, -0.2, 0.5])
    uv, _ = project(CAMERA, pose, xyz)
    ids = np.arange(n_points, dtype=np.int64)
    index = MapIndex({"ref.png": ids}, ids, xyz)
    return pose, uv, index, rng


def test_a_pose_the_matches_support_throughout_is_accepted():
    pose, uv, index, rng = scene()
    keypoints = uv + rng.normal(0, 0.5, uv.shape)
    matches = {"ref.png": np.stack([np.arange(len(uv)), np.arange(len(uv))], 1)}
    ok, reason, (ia, ib, dt, dr, ft, fr) = accept(CAMERA, pose, keypoints, matches, index, min_inliers=15, half_min_inliers=8,
                                                  num_inliers=400, agreement=(0.25, 2.0), ransac_max_error=12.0, seed=0)
    assert ok and reason == ""
    assert ia > 150 and ib > 150 and dt < 0.25 and dr < 2.0 and ft < 0.25 and fr < 2.0


def test_the_rule_in_a_scaled_model_with_its_agreement_scaled_decides_the_same():
    """A model in its own units (adaptloc.scale): the scene and pose scaled by 0.01 and by
    100, its units known to the map and the agreement's metres scaled alike, give the same
    decision and inliers and the disagreements scaled (the poses are solved in metres:
    pycolmap's refinement stops at absolute tolerances); the metres read unscaled in the
    ×100 model reject the pose."""
    pose, uv, index, rng = scene()
    keypoints = uv + rng.normal(0, 2.0, uv.shape)
    matches = {"ref.png": np.stack([np.arange(len(uv)), np.arange(len(uv))], 1)}

    def rule(scale, metres=0.05):
        scaled = MapIndex(index.point_ids, index.ids, scale * index.xyz, units_per_metre=scale)
        return accept(CAMERA, Pose(pose.R, scale * pose.t), keypoints, matches, scaled, min_inliers=15, half_min_inliers=8,
                      num_inliers=400, agreement=(metres * scale, 2.0), ransac_max_error=12.0, seed=0)

    ok, _, numbers = rule(1.0)
    assert ok
    for scale in (0.01, 100.0):
        ok_s, _, numbers_s = rule(scale)
        assert ok_s and numbers_s[:2] == numbers[:2]
        assert np.allclose([numbers_s[2], numbers_s[4]], [scale * numbers[2], scale * numbers[4]], rtol=1e-6)
    assert not rule(100.0, metres=0.05 / 100.0)[0]


def test_a_small_coincidental_consensus_is_rejected_by_the_halves():
    """20 correspondences consistent with the pose among 380 random ones: enough inliers
    for the first check, but each half holds ~10 of them, too few to find the pose again."""
    pose, uv, index, rng = scene()
    keypoints = uv.copy()
    keypoints[20:] = np.c_[rng.uniform(0, 640, 380), rng.uniform(0, 480, 380)]
    matches = {"ref.png": np.stack([np.arange(len(uv)), np.arange(len(uv))], 1)}
    ok, reason, _ = accept(CAMERA, pose, keypoints, matches, index, min_inliers=15, half_min_inliers=8,
                           num_inliers=20, agreement=(0.25, 2.0), ransac_max_error=4.0, seed=0)
    assert not ok and ("disagree" in reason or "no pose" in reason or "inliers <" in reason), reason


def test_the_halves_share_no_query_keypoint():
    """A keypoint matched to three reference images has three correspondences: all of them
    go to one half, so the halves are not two views of the same measurements."""
    kp_idx = np.repeat(np.arange(50), 3)
    a, b = split_halves(kp_idx, seed=0)
    assert len(a) + len(b) == len(kp_idx) and not set(kp_idx[a]) & set(kp_idx[b])
    assert abs(len(set(kp_idx[a])) - len(set(kp_idx[b]))) <= 1


def test_a_pose_the_halves_do_not_find_again_is_rejected():
    """The halves agree with each other but the pose given for acceptance is 1 m away:
    the accepted pose must agree with both halves."""
    pose, uv, index, rng = scene()
    matches = {"ref.png": np.stack([np.arange(len(uv)), np.arange(len(uv))], 1)}
    moved = Pose(pose.R, pose.t + np.array([1.0, 0.0, 0.0]))
    ok, reason, numbers = accept(CAMERA, moved, uv + rng.normal(0, 0.5, uv.shape), matches, index, min_inliers=15,
                                 half_min_inliers=8, num_inliers=400, agreement=(0.25, 2.0), ransac_max_error=12.0, seed=0)
    assert not ok and "disagrees with a half" in reason and numbers[2] < 0.25 and numbers[4] > 0.9


def test_each_half_needs_its_own_inliers():
    pose, uv, index, rng = scene()
    matches = {"ref.png": np.stack([np.arange(len(uv)), np.arange(len(uv))], 1)}
    ok, reason, (ia, ib, *_) = accept(CAMERA, pose, uv + rng.normal(0, 0.5, uv.shape), matches, index, min_inliers=15,
                                      half_min_inliers=1000, num_inliers=400, agreement=(0.25, 2.0), ransac_max_error=12.0,
                                      seed=0)
    assert not ok and reason == f"a half has {min(ia, ib)} inliers < 1000"


def test_too_few_inliers_or_no_pose_is_rejected_before_the_halves():
    pose, uv, index, _ = scene()
    ok, reason, _ = accept(CAMERA, pose, uv, {}, index, min_inliers=15, half_min_inliers=8, num_inliers=14,
                           agreement=(0.25, 2.0), ransac_max_error=12.0, seed=0)
    assert not ok and reason == "14 inliers < 15"
    ok, reason, _ = accept(CAMERA, None, uv, {}, index, min_inliers=15, half_min_inliers=8, num_inliers=0,
                           agreement=(0.25, 2.0), ransac_max_error=12.0, seed=0)
    assert not ok and reason == "not localized"


def test_pseudo_validation_roles_are_fixed_by_name():
    names = [f"q{i}" for i in range(2000)]
    roles = [pseudo_role(n, 0.2, 0) for n in names]
    assert 0.17 < roles.count("val") / len(roles) < 0.23
    assert roles == [pseudo_role(n, 0.2, 0) for n in names]
    assert {pseudo_role(n, 0.0, 0) for n in names} == {"train"}


def test_streams_at_every_seed_start_from_the_same_seed():
    methods = normalize_methods({"pretrained": {"losses": {}}, "ours": {"losses": {"corres": "auto"}}})
    methods |= sweep_methods(methods, {"seeds": [0, 1]})
    online = dict(seeds=[0, 1], streams={"online": dict(start="ours", method="ours", labels="estimated"),
                                         "online-zero": dict(start="pretrained", method="ours", labels="estimated")})
    streams = resolve_streams(online, methods, base_seed=0)
    assert set(streams) == {"online", "online-seed1", "online-zero", "online-zero-seed1"}
    assert streams["online-seed1"].start == "ours-seed1" and streams["online-seed1"].seed == 1
    assert streams["online-zero-seed1"].start == "pretrained" and streams["online-zero-seed1"].validation == "pseudo"
    assert streams["online"].validation == "fewshot"
    with pytest.raises(StreamError, match="add 2 to sweeps.seeds"):
        resolve_streams(dict(online, seeds=[2]), methods, base_seed=0)
    with pytest.raises(StreamError, match="'nope' is not a method"):
        resolve_streams(dict(online, streams={"x": dict(start="nope", method="ours", labels="estimated")}), methods, 0)
    with pytest.raises(StreamError, match="trains nothing"):
        resolve_streams(dict(online, streams={"x": dict(start="ours", method="pretrained", labels="estimated")}), methods, 0)


def test_a_stream_follows_another_at_its_own_seed():
    methods = normalize_methods({"pretrained": {"losses": {}}, "ours": {"losses": {"corres": "auto"}}})
    methods |= sweep_methods(methods, {"seeds": [0, 1]})
    streams = {"online": dict(start="ours", method="ours", labels="estimated"),
               "online-steps": dict(start="ours", method="ours", labels="estimated", accept="none", follows="online"),
               "online-oracle": dict(start="ours", method="ours", labels="ground_truth", follows="online")}
    got = resolve_streams(dict(seeds=[0, 1], streams=streams), methods, base_seed=0)
    assert got["online-steps"].follows == "online" and got["online-oracle-seed1"].follows == "online-seed1"
    assert got["online"].follows is None
    bad = {"nobody": dict(streams, x=dict(start="ours", method="ours", labels="estimated", follows="nope")),
           "a control": dict(streams, x=dict(start="ours", method="ours", labels="estimated", follows="online-steps")),
           "another start": dict(streams, x=dict(start="pretrained", method="ours", labels="estimated", follows="online")),
           # by the rule with estimated labels it would take queries it may not have localized
           "estimated labels": dict(streams, x=dict(start="ours", method="ours", labels="estimated", follows="online"))}
    for why, config in bad.items():
        with pytest.raises(StreamError, match="online.streams.x"):
            resolve_streams(dict(seeds=[0], streams=config), methods, base_seed=0)


def test_a_keep_rule_that_reads_ground_truth_is_refused_where_there_is_none():
    from adaptloc.online import check_keep

    methods = normalize_methods({"pretrained": {"losses": {}}, "ours": {"losses": {"corres": "auto"}}})
    streams = {"online": dict(start="ours", method="ours", labels="estimated", keep="ground_truth"),
               "online-steps": dict(start="ours", method="ours", labels="estimated", accept="none", follows="online",
                                    keep="ground_truth")}
    got = resolve_streams(dict(seeds=[0], streams=streams), methods, base_seed=0, ground_truth=False, dataset="aachen")
    assert got["online"].keep == "ground_truth"
    check_keep(got["online"], "demo", ground_truth=True)
    with pytest.raises(StreamError, match=r"online stream online: keep: ground_truth .* aachen has no ground truth.*"
                                          r"keep: localization"):
        check_keep(got["online"], "aachen", ground_truth=False)
    check_keep(replace(got["online"], keep="localization"), "aachen", ground_truth=False)
    # a follower keeps by the rule of the stream it follows, so that the two differ in one thing
    with pytest.raises(StreamError, match="online.streams.online-steps: .* give it keep: ground_truth"):
        resolve_streams(dict(seeds=[0], streams=dict(streams, **{"online-steps": dict(streams["online-steps"], keep="matches")})),
                        methods, base_seed=0)
    with pytest.raises(StreamError, match="'recall' is not a keep rule"):
        resolve_streams(dict(seeds=[0], streams={"x": dict(start="ours", method="ours", labels="estimated", keep="recall")}),
                        methods, base_seed=0)


def test_the_keep_rule_counts_validation_images_within_the_agreement():
    from adaptloc.keep import LocalizationScore, score_localization
    from adaptloc.localization import PoseEstimate, QueryResult

    truth = Pose(np.eye(3), np.zeros(3))

    def result(name, dx, inliers):
        est = PoseEstimate(Pose(np.eye(3), np.array([dx, 0.0, 0.0])), inliers, 2 * inliers, np.zeros(0, np.int64),
                           np.zeros(0, np.int64), np.zeros(0, bool))
        return QueryResult(name, est.pose, est, False, 3 * inliers, 0.0)

    results = [result("a", 0.1, 40), result("b", 0.1, 5), result("c", 3.0, 90), result("d", 0.2, 20)]
    score = score_localization(results, dict.fromkeys("abcd", truth), min_inliers=8, agreement=(0.5, 5.0))
    assert score == LocalizationScore(images=4, agreeing=2, inliers=60)  # b: too few inliers; c: 3 m off
    # in a model of 10 units per metre, 0.5 m is 5 units: c agrees
    assert score_localization(results, dict.fromkeys("abcd", truth), min_inliers=8, agreement=(0.5, 5.0),
                              units_per_metre=10.0).agreeing == 3
    assert LocalizationScore(4, 2, 60).beats(LocalizationScore(4, 1, 900))  # more images first
    assert LocalizationScore(4, 2, 61).beats(LocalizationScore(4, 2, 60))  # then inliers
    assert not LocalizationScore(4, 2, 60).beats(LocalizationScore(4, 2, 60))  # a tie rolls back


def test_replayed_few_shot_pairs_take_the_share_asked_for():
    from adaptloc.adaptation import replay_repeats

    assert replay_repeats(300, 100, None) == 1  # uniform: every pair once
    assert replay_repeats(0, 100, 0.5) == 1 and replay_repeats(300, 0, 0.5) == 1  # nothing to weigh against
    assert replay_repeats(300, 100, 0.5) == 3  # 300 few-shot pair entries beside 300 accepted

    def share_of(k, accepted, replayed):
        return k * replayed / (accepted + k * replayed)

    for accepted, replayed, share in [(1100, 110, 0.5), (370, 110, 0.4), (2000, 90, 0.3)]:
        k = replay_repeats(accepted, replayed, share)
        assert k > 1
        # No other whole number of repeats comes closer to the share, within the rounding of k.
        assert abs(share_of(k, accepted, replayed) - share) <= abs(share_of(k - 1, accepted, replayed) - share)
        assert abs(share_of(k, accepted, replayed) - share) <= abs(share_of(k + 1, accepted, replayed) - share) + 0.02
    assert replay_repeats(50, 110, 0.5) == 1  # never fewer than once
    with pytest.raises(ValueError, match="fewshot_share"):
        replay_repeats(300, 100, 1.0)


def test_the_oracle_and_the_control_read_the_decisions_of_the_stream_they_follow(tmp_path):
    """In the DAG of the default streams: the oracle's labels of a round read `online`'s
    acceptance of that round, and the control's update reads it too (its rounds)."""
    import yaml

    from adaptloc.config import CONFIG

    from .workflow import snakemake, write_config

    config = yaml.safe_load(CONFIG.read_text())
    cfg = write_config(tmp_path / "config.yaml", config)
    r = snakemake(tmp_path, cfg, "results/demo/online/online-oracle/round2/night/correspondences.h5",
                  "results/demo/online/online-steps/round2/night/model.pt")
    assert r.returncode == 0, r.stderr[-3000:]
    jobs = (r.stdout + r.stderr).split("\n\n")
    labels = next(j for j in jobs if "rule online_labels:" in j and "output: results/demo/online/online-oracle/round2" in j)
    assert "results/demo/online/online/round2/night/acceptance.csv" in labels
    update = next(j for j in jobs if "rule online_adapt:" in j and "output: results/demo/online/online-steps/round2" in j)
    assert "results/demo/online/online/round2/night/acceptance.csv" in update
