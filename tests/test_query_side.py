"""Registration, training correspondences, localization and recall on a scene whose
answer is known (points seen by five reference cameras, see fixtures.write_point_scene)."""
from functools import partial

import h5py
import numpy as np
import pytest

from adaptloc.camera import Camera
from adaptloc.correspondences import build_correspondences, read_correspondences, unoccluded, write_correspondences
from adaptloc.datasets.base import Dataset, View
from adaptloc.evaluation import method_recall
from adaptloc.geometry import Pose, pose_errors, qvec_to_rotmat
from adaptloc.io.h5 import atomic_h5, read_matches, write_features, write_matches
from adaptloc.localization import MapIndex, localize_queries
from adaptloc.matching import match_features
from adaptloc.pairs import pairs_from_poses
from adaptloc.registration import (LearnedCheck, TooFewImagesError, check_enough_kept, learned_support, read_registrations,
                                   register_images, write_registrations)
from adaptloc.sfm import triangulate_model
from adaptloc.vocabulary import assign_words

from .fixtures import CAMERA, observe, pipeline_options, project, write_point_scene


def turn(deg: float) -> np.ndarray:
    a = np.radians(deg) / 2
    return qvec_to_rotmat([np.cos(a), 0, np.sin(a), 0])  # about the y axis


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    d = tmp_path_factory.mktemp("world")
    scene = write_point_scene(d)
    pairs = pairs_from_poses(scene["views"], **pipeline_options("pairs", num_pairs=4, depth_range=(5.0, 20.0)))
    match_features(d / "features.h5", pairs, d / "matches.h5")
    (d / "images").mkdir()
    triangulate_model(scene["views"], d / "images", d / "features.h5", d / "matches.h5", pairs, d / "sfm", **pipeline_options("sfm", min_points=1000))
    # Targets: one among the references, one looking away (sees nothing of the scene).
    rng = np.random.default_rng(1)
    targets = [View("query/night/a.jpg", CAMERA, Pose.from_center(turn(5), [0.5, 0.2, 0.5])),
               View("query/night/b.jpg", CAMERA, Pose.from_center(turn(180), [0, 0, 0]))]
    with atomic_h5(d / "queries.h5") as f:
        for t in targets:
            features, _ = observe(t, scene["X"], scene["desc"], rng)
            if len(features.keypoints) == 0:  # nothing in view: a few random features
                features.keypoints, features.descriptors = rng.uniform(0, 400, (20, 2)).astype(np.float32), scene["desc"][:20]
                features.scores = np.ones(20, np.float32)
            write_features(f, t.name, features)
    refs = [v.name for v in scene["views"]]
    query_pairs = [(t.name, r) for t in targets for r in refs]
    match_features(d / "queries.h5", query_pairs, d / "query_matches.h5", features_path1=d / "features.h5")
    return dict(scene, targets=targets, refs=refs)


def _register(world, learned):
    d = world["dir"]
    return register_images(world["targets"], {t.name: "train" for t in world["targets"]},
                           {t.name: world["refs"] for t in world["targets"]}, d / "queries.h5", d / "query_matches.h5", d / "sfm",
                           min_inliers=15, refine_with_gt=False, ransac_max_error=12.0, learned=learned)


def test_registration_keeps_only_images_with_enough_inliers(world, tmp_path):
    results = _register(world, None)
    good, bad = results
    assert good.kept and good.num_inliers > 500 and good.reason == "" and good.learned_support == -1
    dt, dr = pose_errors(good.pose, world["targets"][0].pose)
    assert dt < 0.02 and dr < 0.1
    assert not bad.kept and bad.training_pose is None and bad.reason
    path = write_registrations(results, tmp_path / "registration.h5")
    with h5py.File(path, "r") as f:  # readable with plain h5py
        assert bool(f["query/night/a.jpg/kept"][()]) and f["query/night/b.jpg"].attrs["reason"] == bad.reason
    back = read_registrations(path)
    assert [r.kept for r in back] == [True, False] and np.allclose(back[0].training_pose.t, good.pose.t)
    check_enough_kept(results, 1, path)
    with pytest.raises(TooFewImagesError, match=r"of 2 training images 1 passed the inlier filter and 1 the learned-feature check, "
                                                r"fewer than min_train_images = 2; best rejected: query/night/b.jpg"):
        check_enough_kept(results, 2, path)


def test_learned_check_keeps_a_supported_pose_and_rejects_a_wrong_one(world, tmp_path):
    """Here the 'learned' features and map are the same world's: the right pose explains
    most of their matches, the pose 5 m away or turned by 167° (the demo's false
    registrations) almost none."""
    import pycolmap

    d = world["dir"]
    good, bad = _register(world, LearnedCheck(d / "queries.h5", d / "query_matches.h5", d / "sfm", 100))
    assert good.kept and good.learned_support > 500 and not bad.kept and bad.learned_support == -1  # bad failed the first filter
    target = world["targets"][0]
    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(d / "sfm")))
    with h5py.File(d / "queries.h5", "r") as f:
        keypoints = f[target.name]["keypoints"][()]
    with h5py.File(d / "query_matches.h5", "r") as f:
        matches = {r: read_matches(f, target.name, r)[0] for r in world["refs"]}
    support = partial(learned_support, CAMERA, keypoints=keypoints, matches=matches, index=index, max_error=12.0)
    assert support(pose=target.pose) > 500
    shifted = Pose(target.pose.R, target.pose.t + np.array([5.0, 0, 0]))
    turned = Pose(turn(167) @ target.pose.R, target.pose.t)
    assert support(pose=shifted) < 15 and support(pose=turned) < 15
    # With the right SIFT pose but learned features that match nothing, the image is rejected.
    with atomic_h5(d / "empty_matches.h5") as f:
        for r in world["refs"]:
            write_matches(f, target.name, r, np.full(len(keypoints), -1), np.zeros(len(keypoints), np.float32))
    results = _register(dict(world, targets=world["targets"][:1]), LearnedCheck(d / "queries.h5", d / "empty_matches.h5", d / "sfm", 100))
    assert not results[0].kept and "explains 0 learned-feature matches < 15" in results[0].reason
    with pytest.raises(TooFewImagesError, match="of 1 training images 1 passed the inlier filter and 0 the learned-feature check"):
        check_enough_kept(results, 1, tmp_path / "r.h5")


def test_correspondences_reproject_the_map_into_the_target(world, tmp_path):
    target = world["targets"][0]
    vocabulary = world["desc"][:8]
    pairs = build_correspondences([(target.name, "train", CAMERA, target.pose)], world["dir"] / "sfm",
                                  {v.name: v.pose for v in world["views"]}, world["dir"] / "features.h5", vocabulary,
                                  **pipeline_options("correspondences", max_pairs=3, min_correspondences=100))
    assert len(pairs) == 3
    with h5py.File(world["dir"] / "features.h5", "r") as f:
        for p in pairs:
            assert len(p.source_keypoint) > 500
            ref = next(v for v in world["views"] if v.name == p.reference)
            kp = f[p.reference]["keypoints"][()][p.source_keypoint]
            np.testing.assert_allclose(p.source_xy, kp)
            # The true scene point behind each source keypoint lands where the target's pose says.
            nearest = np.array([np.argmin(np.linalg.norm(project(ref, world["X"]) - k, axis=1)) for k in kp[:50]])
            err = np.linalg.norm(project(target, world["X"][nearest]) - p.target_xy[:50], axis=1)
            assert np.median(err) < 0.5
            assert np.array_equal(p.word, assign_words(f[p.reference]["descriptors"][()].T[p.source_keypoint], vocabulary))
    path = write_correspondences(pairs, [(target.name, "train", CAMERA, target.pose)], tmp_path / "c.h5")
    back = read_correspondences(path)
    assert sorted(len(p.source_keypoint) for p in back) == sorted(len(p.source_keypoint) for p in pairs)


def test_sparse_depth_test_drops_points_behind_nearer_ones():
    uv = np.array([[10.0, 10], [11, 12], [50, 50], [13, 9]])
    z = np.array([5.0, 20.0, 20.0, 5.2])
    keep = unoccluded(uv, z, np.ones(4, bool), cell=8.0, tolerance=0.1)
    assert keep.tolist() == [True, False, True, True]
    # A nearer point one cell to the right occludes [10, 10]'s neighbour only with a neighbourhood.
    uv, z = np.array([[10.0, 10], [18, 10], [40, 40]]), np.array([20.0, 5.0, 20.0])
    assert unoccluded(uv, z, np.ones(3, bool), 8.0, 0.1).tolist() == [True, True, True]
    assert unoccluded(uv, z, np.ones(3, bool), 8.0, 0.1, neighbourhood=1).tolist() == [False, True, True]
    assert unoccluded(uv, z, np.array([True, False, True]), 8.0, 0.1, neighbourhood=1).tolist() == [True, False, True]


def test_localization_and_fallback(world):
    d = world["dir"]
    index = MapIndex.from_reconstruction(__import__("pycolmap").Reconstruction(str(d / "sfm")))
    ref_poses = {v.name: v.pose for v in world["views"]}
    pairs = {t.name: world["refs"] for t in world["targets"]}
    localization = pipeline_options("localization")
    results = localize_queries(world["targets"], pairs, d / "queries.h5", d / "query_matches.h5", d / "features.h5", index, ref_poses,
                               ransac_max_error=localization["ransac_max_error"], min_inliers=0, fallback="none")
    dt, dr = pose_errors(results[0].pose, world["targets"][0].pose)
    assert dt < 0.02 and dr < 0.1 and not results[0].fallback
    strict = localize_queries(world["targets"], pairs, d / "queries.h5", d / "query_matches.h5", d / "features.h5", index, ref_poses,
                              ransac_max_error=localization["ransac_max_error"], min_inliers=100, fallback="top_retrieved")
    assert strict[1].fallback and strict[1].pose is ref_poses[world["refs"][0]]


def test_recall_counts_missing_poses_as_misses_and_leaves_unknown_conditions_empty():
    cam = Camera("SIMPLE_PINHOLE", 10, 10, (10.0, 5, 5))
    truth = [Pose.from_center(np.eye(3), [i, 0, 0]) for i in range(4)]
    ds = Dataset("d", None, None, [], {
        "night": [View(f"query/night/{i}.jpg", cam, truth[i]) for i in range(4)],
        "day": [View("query/day/x.jpg", cam)],
    }, ["night"])
    poses = {"0.jpg": truth[0], "1.jpg": Pose.from_center(np.eye(3), [1.3, 0, 0]), "2.jpg": Pose.from_center(turn(7), truth[2].center)}
    table, errors = method_recall("m", ds, {"night": [f"query/night/{i}.jpg" for i in range(4)], "day": ["query/day/x.jpg"]}, poses,
                                  [(0.25, 2.0), (0.5, 5.0), (5.0, 10.0)])
    night = table[table.condition == "night"].set_index("threshold_m").recall
    assert night[0.25] == pytest.approx(25) and night[0.5] == pytest.approx(50) and night[5.0] == pytest.approx(75)
    assert table[table.condition == "night"].n_queries.eq(4).all()
    assert table[table.condition == "day"].recall.isna().all()
    assert errors.localized.tolist() == [True, True, True, False, False]


def test_matching_onto_map_keypoints_only(world, tmp_path):
    """matching.map_keypoints_only: each query is matched to the reference keypoints with a
    3D point only, by the same mutual-nearest-neighbour rule, indices into the full list."""
    import torch

    from adaptloc.io.h5 import open_h5, read_features
    from adaptloc.localization import map_keypoints
    from adaptloc.matching import mutual_nearest_neighbours

    d = world["dir"]
    observing = map_keypoints(d / "sfm")
    query, ref = world["targets"][0].name, world["refs"][0]
    with open_h5(d / "features.h5") as f:
        n_ref = len(read_features(f, ref).keypoints)
    assert 0 < len(observing[ref]) < n_ref  # some keypoints observe no point: the case that matters
    match_features(d / "queries.h5", [(query, ref)], tmp_path / "m.h5", features_path1=d / "features.h5", candidates1=observing)
    with h5py.File(tmp_path / "m.h5") as f:
        m0, _ = read_matches(f, query, ref)
    assert len(m0) > 100 and np.isin(m0[:, 1], observing[ref]).all()
    with open_h5(d / "queries.h5") as fq, open_h5(d / "features.h5") as fr:
        q, r = read_features(fq, query).descriptors, read_features(fr, ref).descriptors
    expected, _ = mutual_nearest_neighbours(torch.from_numpy(q), torch.from_numpy(r[observing[ref]]))
    rows = np.flatnonzero(expected.numpy() >= 0)
    assert np.array_equal(m0, np.stack([rows, observing[ref][expected.numpy()[rows]]], 1))
    with pytest.raises(ValueError, match="no entry among the candidate keypoints"):
        match_features(d / "queries.h5", [(query, ref)], tmp_path / "n.h5", features_path1=d / "features.h5", candidates1={})
    # A reference image that observes no map point: nothing to match, for MNN and SIFT's rule alike.
    for method in ("mnn", "sift"):
        match_features(d / "queries.h5", [(query, ref)], tmp_path / f"e-{method}.h5", method=method,
                       features_path1=d / "features.h5", candidates1={ref: np.zeros(0, np.int64)})
        with h5py.File(tmp_path / f"e-{method}.h5") as f:
            assert len(read_matches(f, query, ref)[0]) == 0


def test_matching_from_the_query_keypoint_budget(world, tmp_path):
    """matching.query_max_keypoints: only the query's k strongest keypoints are matched (with
    every reference keypoint, or the map's only), by the same rule, indices into the full lists."""
    import torch

    from adaptloc.io.h5 import open_h5, read_features
    from adaptloc.localization import map_keypoints
    from adaptloc.matching import mutual_nearest_neighbours, strongest_keypoints

    d = world["dir"]
    query, ref = world["targets"][0].name, world["refs"][0]
    with open_h5(d / "queries.h5") as fq, open_h5(d / "features.h5") as fr:
        q, r = read_features(fq, query), read_features(fr, ref).descriptors
    k = len(q.keypoints) // 2
    keep = strongest_keypoints(q.scores, k)
    observing = map_keypoints(d / "sfm")
    for candidates, columns in ((None, np.arange(len(r))), (observing, observing[ref])):
        out = tmp_path / f"m-{candidates is None}.h5"
        match_features(d / "queries.h5", [(query, ref)], out, features_path1=d / "features.h5", candidates1=candidates,
                       max_keypoints0=k)
        with h5py.File(out) as f:
            m0, _ = read_matches(f, query, ref)
        expected, _ = mutual_nearest_neighbours(torch.from_numpy(q.descriptors[keep]), torch.from_numpy(r[columns]))
        rows = np.flatnonzero(expected.numpy() >= 0)
        assert len(rows) > 50 and np.array_equal(m0, np.stack([keep[rows], columns[expected.numpy()[rows]]], 1))
    # A budget at or above the query's keypoints is every keypoint: the same bytes as no budget.
    match_features(d / "queries.h5", [(query, ref)], tmp_path / "all.h5", features_path1=d / "features.h5")
    match_features(d / "queries.h5", [(query, ref)], tmp_path / "big.h5", features_path1=d / "features.h5",
                   max_keypoints0=len(q.keypoints))
    with h5py.File(tmp_path / "all.h5") as a, h5py.File(tmp_path / "big.h5") as b:
        assert np.array_equal(read_matches(a, query, ref)[0], read_matches(b, query, ref)[0])
