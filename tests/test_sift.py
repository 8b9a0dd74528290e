import cv2
import numpy as np
import pytest
import skimage.data
import torch

from adaptloc.backbones.sift import SiftExtractor
from adaptloc.matching import sift_ratio_matches

from .conftest import shared_data


@pytest.fixture(scope="module")
def warped_pair():
    image = np.ascontiguousarray(skimage.data.astronaut())
    H = np.array([[0.9, 0.08, 20], [-0.05, 0.95, 15], [1e-4, 0, 1]])
    return image, cv2.warpPerspective(image, H, (512, 512)), H


def test_sift_keypoints_use_the_hloc_pixel_convention(warped_pair):
    image, warped, H = warped_pair
    sift = SiftExtractor(max_keypoints=2000)
    a, b = sift.extract(image), sift.extract(warped)
    assert a.descriptors.dtype == np.uint8 and a.descriptors.shape[1] == 128 and a.image_size == (512, 512)
    m0, _ = sift_ratio_matches(torch.from_numpy(a.descriptors), torch.from_numpy(b.descriptors))
    i = np.flatnonzero(m0.numpy() >= 0)
    # cv2.warpPerspective maps pixel centres with (0, 0) at the top-left centre, as our files do.
    p = np.concatenate([a.keypoints[i], np.ones((len(i), 1))], 1) @ H.T
    err = np.linalg.norm(p[:, :2] / p[:, 2:] - b.keypoints[m0.numpy()[i]], axis=1)
    assert len(i) > 200 and np.median(err) < 0.5


def test_torch_sift_matching_agrees_with_colmaps_matcher(warped_pair):
    import pycolmap

    image, warped, _ = warped_pair
    sift = SiftExtractor(max_keypoints=2000)
    a, b = sift.extract(image), sift.extract(warped)
    matcher = pycolmap.FeatureMatcher.create(pycolmap.FeatureMatchingOptions(), device=pycolmap.Device.cpu)

    def descriptors(d):
        return pycolmap.FeatureDescriptors(pycolmap.FeatureExtractorType.SIFT, np.ascontiguousarray(d))

    theirs = {tuple(m) for m in matcher.match(pycolmap.FeatureKeypoints(), descriptors(a.descriptors),
                                              pycolmap.FeatureKeypoints(), descriptors(b.descriptors)).tolist()}
    m0, _ = sift_ratio_matches(torch.from_numpy(a.descriptors), torch.from_numpy(b.descriptors))
    ours = {(i, int(j)) for i, j in enumerate(m0.tolist()) if j >= 0}
    # COLMAP normalises in integers; the float rule differs only at the thresholds.
    assert len(ours & theirs) >= 0.95 * max(len(ours), len(theirs))


def test_sift_on_the_real_leuven_exposure_sequence():
    root = shared_data("oxford_leuven")
    sift = SiftExtractor(max_keypoints=4000)
    a = sift.extract(cv2.imread(str(root / "img1.ppm"))[:, :, ::-1].copy())
    b = sift.extract(cv2.imread(str(root / "img3.ppm"))[:, :, ::-1].copy())
    H = np.loadtxt(root / "H1to3p")
    m0, _ = sift_ratio_matches(torch.from_numpy(a.descriptors), torch.from_numpy(b.descriptors))
    i = np.flatnonzero(m0.numpy() >= 0)
    p = np.concatenate([a.keypoints[i], np.ones((len(i), 1))], 1) @ H.T
    err = np.linalg.norm(p[:, :2] / p[:, 2:] - b.keypoints[m0.numpy()[i]], axis=1)
    assert (err < 3).sum() > 300 and (err < 3).mean() > 0.8


def test_sift_worker_processes_write_what_one_process_writes(tmp_path):
    import h5py

    from adaptloc.features import extract_features

    root = shared_data("oxford_leuven")
    names = ["img1.ppm", "img2.ppm", "img3.ppm"]
    files = {}
    for processes in (1, 2):
        sift = SiftExtractor(max_keypoints=1000, num_threads=processes)
        assert sift.processes == processes
        files[processes] = extract_features(sift, root, names, tmp_path / f"{processes}.h5")
    with h5py.File(files[1], "r") as one, h5py.File(files[2], "r") as two:
        for name in names:
            for key in ("keypoints", "descriptors", "scores"):
                assert np.array_equal(one[name][key][()], two[name][key][()]), (name, key)


def test_strongest_keypoints_are_the_highest_scores_in_file_order():
    from adaptloc.matching import strongest_keypoints

    scores = np.array([1.0, 3.0, 2.0, 3.0, 0.5])
    assert strongest_keypoints(scores, 2).tolist() == [1, 3]
    assert strongest_keypoints(scores, 3).tolist() == [1, 2, 3]
    assert strongest_keypoints(np.array([2.0, 2.0, 2.0]), 2).tolist() == [0, 1]  # a tie goes to the first
    assert strongest_keypoints(scores, 9).tolist() == [0, 1, 2, 3, 4]


def test_matching_the_coarsest_sift_features_only(warped_pair, tmp_path):
    """mapping.max_keypoints: both images keep their k largest-scale features (the finest
    scales go first, as in COLMAP), matched by the same SIFT rule, indices into the full lists."""
    import h5py

    from adaptloc.io.h5 import atomic_h5, read_matches, write_features
    from adaptloc.matching import match_features, strongest_keypoints

    image, warped, _ = warped_pair
    sift = SiftExtractor(max_keypoints=2000)
    a, b = sift.extract(image), sift.extract(warped)
    with atomic_h5(tmp_path / "f.h5", dict(stage="features")) as f:
        write_features(f, "a.jpg", a)
        write_features(f, "b.jpg", b)
    k = 600
    match_features(tmp_path / "f.h5", [("a.jpg", "b.jpg")], tmp_path / "m.h5", method="sift", max_keypoints=k)
    with h5py.File(tmp_path / "m.h5") as f:
        m, _ = read_matches(f, "a.jpg", "b.jpg")
    keep_a, keep_b = strongest_keypoints(a.scores, k), strongest_keypoints(b.scores, k)
    assert len(a.keypoints) > k and a.scores[keep_a].min() >= np.sort(a.scores)[-k]  # the largest scales
    expected, _ = sift_ratio_matches(torch.from_numpy(a.descriptors[keep_a]), torch.from_numpy(b.descriptors[keep_b]))
    rows = np.flatnonzero(expected.numpy() >= 0)
    assert len(rows) > 50
    assert np.array_equal(m, np.stack([keep_a[rows], keep_b[expected.numpy()[rows]]], 1))
