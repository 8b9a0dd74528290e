"""Reference-side stages on data whose answer is known."""
import math

import h5py
import numpy as np
import pytest
import torch

from adaptloc.backbones.base import Features
from adaptloc.datasets.base import View
from adaptloc.features import extract_features
from adaptloc.geometry import Pose
from adaptloc.io.h5 import atomic_h5, read_matches, write_features
from adaptloc.io.images import ImageReadError
from adaptloc.io.pairs import read_pairs, write_pairs
from adaptloc.matching import match_features, mutual_nearest_neighbours
from adaptloc.pairs import pairs_from_poses
from adaptloc.sfm import SfMError, fundamental_from_poses, sampson_error, triangulate_model
from adaptloc.vocabulary import assign_words, build_vocabulary

from .fixtures import CAMERA, pipeline_options, project, write_point_scene


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return write_point_scene(tmp_path_factory.mktemp("scene"))


def test_features_file_is_hloc_layout(scene):
    with h5py.File(scene["dir"] / "features.h5", "r") as f:
        g = f["db"]["0.jpg"]  # '/' in names are nested groups
        assert g["keypoints"].dtype == np.float32 and g["keypoints"].shape[1] == 2
        assert g["descriptors"].shape == (32, g["keypoints"].shape[0])  # D×N
        assert g["scores"].shape == (g["keypoints"].shape[0],)
        assert list(g["image_size"][()]) == [640, 480]
        assert "adaptloc_version" in f.attrs


def test_mutual_nearest_neighbours_is_symmetric():
    g = torch.Generator().manual_seed(1)
    a = torch.nn.functional.normalize(torch.randn(200, 16, generator=g), dim=1)
    b = torch.nn.functional.normalize(torch.cat([a[:120] + 0.05 * torch.randn(120, 16, generator=g), torch.randn(150, 16, generator=g)]), dim=1)
    m0, s0 = mutual_nearest_neighbours(a, b)
    m1, _ = mutual_nearest_neighbours(b, a)
    for i, j in enumerate(m0.tolist()):
        if j >= 0:
            assert m1[j] == i
    assert ((m1 >= 0).sum() == (m0 >= 0).sum())
    assert (m0[:120] == torch.arange(120)).float().mean() > 0.95
    strict, _ = mutual_nearest_neighbours(a, b, min_similarity=0.99)
    assert (strict >= 0).sum() < (m0 >= 0).sum() and torch.all(s0[strict >= 0] >= 0.99)


def test_mutual_nearest_neighbours_on_ties():
    """Descriptors whose products are exact (four entries of ±1/2, norm 1): full of ties,
    the same in every chunk. Row i and column j match when j is i's first nearest column
    and i is the first of the rows that chose j and reach its maximum; a duplicated
    descriptor on either side leaves the second copy unmatched."""
    rng = np.random.default_rng(5)

    def unit(n):
        x = np.zeros((n, 16), np.float32)
        for row in x:
            row[rng.choice(16, 4, replace=False)] = rng.choice([-0.5, 0.5], 4)
        return torch.from_numpy(x)

    a, b = unit(60), unit(40)
    sim = (a @ b.T).numpy()
    nn0 = sim.argmax(1)
    reaches = sim[np.arange(60), nn0] == sim.max(0)[nn0]
    first = {j: i for i, j in reversed(list(enumerate(nn0))) if reaches[i]}
    expected = np.array([j if reaches[i] and first[j] == i else -1 for i, j in enumerate(nn0)])
    for chunk in (7, 1024):
        assert np.array_equal(mutual_nearest_neighbours(a, b, chunk=chunk)[0].numpy(), expected)
    distinct = torch.unique(a, dim=0)
    m0, _ = mutual_nearest_neighbours(torch.cat([distinct, distinct[:5]]), distinct, chunk=7)
    assert torch.equal(m0[: len(distinct)], torch.arange(len(distinct))) and (m0[len(distinct) :] == -1).all()
    m0, _ = mutual_nearest_neighbours(distinct, torch.cat([distinct, distinct[:5]]), chunk=7)
    assert torch.equal(m0, torch.arange(len(distinct)))


def test_row_max_is_torch_max_bitwise_ties_and_partial_blocks_included():
    """row_max must give torch.max's values and columns exactly, or matches change: the
    first column of a tied maximum, a row of -inf (every candidate masked), a last partial
    block, and a matrix too narrow for blocks."""
    from adaptloc.reductions import row_max

    g = torch.Generator().manual_seed(0)
    for n, m in ((257, 4096), (9, 4100), (9, 129), (4, 100), (0, 300)):
        sim = torch.randn(n, m, generator=g)
        if n:
            sim[0] = -math.inf
            sim[-1, [3, m - 1]] = 9.0  # a tie across blocks
            sim[-2, m - 1] = 9.0  # the maximum in the last column
        for s in (sim, sim.round(decimals=1)):  # the rounded copy is full of ties
            expected = torch.max(s, dim=1)
            values, columns = row_max(s)
            assert torch.equal(values, expected.values) and torch.equal(columns, expected.indices), (n, m)


def test_row_top2_gives_topk_values_bitwise_and_the_unique_best_column():
    """SIFT's ratio test reads both values and the best column: they must be topk's (a
    tie for the best fails the ratio test, so its columns' order does not matter)."""
    from adaptloc.reductions import row_top2

    g = torch.Generator().manual_seed(0)
    for n, m in ((257, 8192), (9, 4100), (9, 129), (4, 100), (0, 300)):
        sim = torch.randn(n, m, generator=g)
        if n > 2:
            sim[-1, [3, m - 1]] = 9.0  # the two largest in the first and the last block
            sim[-2, [5, 6]] = 9.0  # both in one block
        for s in (sim, sim.round(decimals=1)):
            expected = torch.topk(s, 2, dim=1)
            values, columns = row_top2(s)
            assert torch.equal(values, expected.values), (n, m)
            unique = values[:, 0] > values[:, 1]
            assert torch.equal(columns[unique, 0], expected.indices[unique, 0]), (n, m)
            assert torch.equal(s.gather(1, columns), values)  # the columns hold those values


def test_matchers_equal_their_definitions_on_every_row():
    """Both matchers restrict the reverse search to the columns chosen from desc0's side;
    the result must equal the full two-way definition written out in numpy."""
    from adaptloc.matching import sift_ratio_matches

    rng = np.random.default_rng(3)
    for n, m in ((300, 250), (1, 5), (40, 2)):
        a = rng.random((n, 32)).astype(np.float32)
        b = np.concatenate([a[: min(n, m) // 2] + 0.05 * rng.random((min(n, m) // 2, 32)), rng.random((m - min(n, m) // 2, 32))]).astype(np.float32)
        an, bn = a / np.linalg.norm(a, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True)
        sim = an @ bn.T
        nn0, nn1 = sim.argmax(1), sim.argmax(0)
        expected = np.where(nn1[nn0] == np.arange(n), nn0, -1)
        assert np.array_equal(mutual_nearest_neighbours(torch.from_numpy(an), torch.from_numpy(bn))[0].numpy(), expected)

        dist = np.arccos(np.clip(sim, -1, 1))

        def one_way(d):
            order = np.argsort(d, axis=1)
            best, second = np.take_along_axis(d, order[:, :1], 1)[:, 0], np.take_along_axis(d, order[:, 1:2], 1)[:, 0]
            return np.where((best <= 0.7) & (best < 0.8 * second), order[:, 0], -1)

        if n < 2 or m < 2:
            continue
        m01, m10 = one_way(dist), one_way(dist.T)
        expected = np.where((m01 >= 0) & (m10[np.maximum(m01, 0)] == np.arange(n)), m01, -1)
        assert np.array_equal(sift_ratio_matches(torch.from_numpy(a), torch.from_numpy(b))[0].numpy(), expected)


def test_pairs_need_overlapping_frusta():
    away = Pose.from_center(np.diag([-1.0, 1, -1]), [0, 0, 0])  # same place, looking backwards
    views = [View("a.jpg", CAMERA, Pose.from_center(np.eye(3), [0, 0, 0])),
             View("b.jpg", CAMERA, Pose.from_center(np.eye(3), [1, 0, 0])),
             View("c.jpg", CAMERA, away)]
    assert pairs_from_poses(views, **pipeline_options("pairs", num_pairs=5)) == [("a.jpg", "b.jpg")]


def test_pairs_file_roundtrip_and_unknown_names(tmp_path):
    path = write_pairs([("db/1.jpg", "db/2.jpg")], tmp_path / "pairs.txt")
    assert read_pairs(path) == [("db/1.jpg", "db/2.jpg")]
    with pytest.raises(ValueError, match="unknown image names: db/2.jpg"):
        read_pairs(path, known={"db/1.jpg"})


def test_sampson_error_is_zero_for_true_correspondences(scene):
    v0, v1 = scene["views"][:2]
    X = scene["X"][:50]
    assert np.all(sampson_error(fundamental_from_poses(v0, v1), project(v0, X), project(v1, X)) < 1e-6)
    # Horizontal epipolar lines: a 5 px vertical offset is shared by both images, 5/√2 each.
    off = sampson_error(fundamental_from_poses(v0, v1), project(v0, X), project(v1, X) + [0, 5])
    np.testing.assert_allclose(off, 5 / np.sqrt(2), rtol=1e-6)


def test_matching_and_triangulation_recover_the_scene(scene, tmp_path):
    pairs = pairs_from_poses(scene["views"], **pipeline_options("pairs", num_pairs=4, depth_range=(5.0, 20.0)))
    assert len(pairs) == 10
    match_features(scene["dir"] / "features.h5", pairs, tmp_path / "matches.h5")
    with h5py.File(tmp_path / "matches.h5", "r") as f:
        m, s = read_matches(f, *pairs[0])
        m_rev, _ = read_matches(f, pairs[0][1], pairs[0][0])
        assert len(m) > 1000 and np.array_equal(m_rev, m[:, ::-1])
    (tmp_path / "images").mkdir()
    out = triangulate_model(scene["views"], tmp_path / "images", scene["dir"] / "features.h5", tmp_path / "matches.h5",
                            pairs, tmp_path / "sfm", **pipeline_options("sfm", min_points=1000))
    import pycolmap

    rec = pycolmap.Reconstruction(str(out))
    assert rec.num_points3D() > 2000
    assert rec.compute_mean_reprojection_error() < 1.0
    errors = [np.linalg.norm(scene["X"] - p.xyz, axis=1).min() for p in rec.points3D.values()]
    assert np.median(errors) < 0.05
    with pytest.raises(SfMError, match="too few"):
        triangulate_model(scene["views"], tmp_path / "images", scene["dir"] / "features.h5", tmp_path / "matches.h5",
                          pairs[:1], tmp_path / "sfm_small", **pipeline_options("sfm", min_points=10_000))
    assert not (tmp_path / "sfm_small").exists()


def test_vocabulary_words_cover_clusters(tmp_path):
    rng = np.random.default_rng(0)
    centres = rng.normal(size=(8, 16)) * 5
    with atomic_h5(tmp_path / "f.h5") as f:
        for i in range(10):
            labels = rng.integers(0, 8, 400)
            d = (centres[labels] + rng.normal(size=(400, 16)) * 0.1).astype(np.float32)
            write_features(f, f"db/{i}.jpg", Features(np.zeros((400, 2), np.float32), d, np.ones(400, np.float32), (10, 10)))
    path = build_vocabulary(tmp_path / "f.h5", tmp_path / "vocab.h5", num_words=8, num_images=10, per_image=200, seed=0)
    with h5py.File(path, "r") as f:
        words = f["centres"][()]
        assert f["sizes"][()].sum() == 2000 and f.attrs["num_words"] == 8
    assert len(set(assign_words(centres.astype(np.float32), words))) == 8


def test_missing_image_is_named_and_leaves_no_file(tmp_path):
    class Identity:
        name = "none"

        def extract(self, image):
            raise AssertionError("not reached")

    with pytest.raises(ImageReadError, match="missing.jpg does not exist"):
        extract_features(Identity(), tmp_path, ["missing.jpg"], tmp_path / "out.h5")
    assert not list(tmp_path.glob("out.h5*"))
    (tmp_path / "broken.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(ImageReadError, match="broken.jpg cannot be decoded"):
        extract_features(Identity(), tmp_path, ["broken.jpg"], tmp_path / "out.h5")
    assert not list(tmp_path.glob("out.h5*"))
