"""Cross-checks of every dataset adapter (Aachen, RobotCar, synthetic) on layouts written
in the real formats: images against intrinsics, ground truth against queries, and the
quaternions of pose files."""
import logging
import shutil

import numpy as np
import pytest

from adaptloc.datasets import DatasetError, load_dataset
from adaptloc.datasets.synthetic import generate
from adaptloc.geometry import Pose
from adaptloc.io.poses import PoseFileError, read_poses, write_poses

from .fixtures import write_aachen_layout
from .test_robotcar import write_image, write_robotcar

NIGHT = "query/night/nexus5x"


def load_aachen(root):
    return load_dataset("aachen", "aachen", root, ["night"])


# ---------------------------------------------------------------- Aachen layout


def test_listed_query_without_image_is_named(tmp_path):
    write_aachen_layout(tmp_path)
    (tmp_path / "images_upright" / NIGHT / "IMG_003.jpg").unlink()
    with pytest.raises(DatasetError, match=rf"night_time_queries_with_intrinsics.txt: 1 of 6 listed queries have no image "
                                           rf"under .*images_upright \({NIGHT}/IMG_003.jpg\); unzip"):
        load_aachen(tmp_path)


def test_query_image_without_intrinsics_is_named(tmp_path):
    write_aachen_layout(tmp_path)
    for i in (7, 8):
        shutil.copy(tmp_path / "images_upright" / NIGHT / "IMG_000.jpg", tmp_path / "images_upright" / NIGHT / f"IMG_00{i}.jpg")
    with pytest.raises(DatasetError, match=rf"2 query images have no intrinsics line in .*queries/\*_time_queries_with_intrinsics.txt "
                                           rf"\({NIGHT}/IMG_007.jpg, {NIGHT}/IMG_008.jpg\); add a line"):
        load_aachen(tmp_path)


def test_query_listed_twice_is_named(tmp_path):
    write_aachen_layout(tmp_path)
    path = tmp_path / "queries" / "night_time_queries_with_intrinsics.txt"
    path.write_text(path.read_text() + path.read_text().splitlines(keepends=True)[0])
    with pytest.raises(DatasetError, match=rf"query {NIGHT}/IMG_000.jpg is listed twice"):
        load_aachen(tmp_path)


def test_reference_image_missing_is_named(tmp_path):
    write_aachen_layout(tmp_path)
    (tmp_path / "images_upright" / "db" / "1002.jpg").unlink()
    with pytest.raises(DatasetError, match=r"1 of 4 reference images of the model are missing \(db/1002.jpg\)"):
        load_aachen(tmp_path)


def test_partial_ground_truth_lists_first_names_and_count(tmp_path):
    write_aachen_layout(tmp_path, n_night=12)
    gt = tmp_path / "ground_truth" / "night.txt"
    gt.write_text("".join(gt.read_text().splitlines(keepends=True)[:5]))
    with pytest.raises(DatasetError, match=r"night.txt: 7 of 12 night queries have no pose "
                                           r"\(IMG_005.jpg, IMG_006.jpg, IMG_007.jpg, IMG_008.jpg, IMG_009.jpg ...\)"):
        load_aachen(tmp_path)


def test_ground_truth_of_unknown_images_is_named(tmp_path):
    write_aachen_layout(tmp_path)
    gt = tmp_path / "ground_truth" / "night.txt"
    gt.write_text(gt.read_text() + "IMG_999.jpg 1 0 0 0 0 0 0\n")
    with pytest.raises(DatasetError, match=r"night.txt: 1 poses name no night query \(IMG_999.jpg\)"):
        load_aachen(tmp_path)


def test_queries_sharing_a_submission_name_are_refused_naming_both(tmp_path):
    """Aachen submissions name queries by file name alone: two cameras' IMG_000.jpg would
    take the same ground-truth pose, and one's pose would overwrite the other's in the
    poses file, ground truth or not."""
    write_aachen_layout(tmp_path)
    src = tmp_path / "images_upright" / NIGHT / "IMG_000.jpg"
    (tmp_path / "images_upright" / "query/night/other").mkdir()
    shutil.copy(src, tmp_path / "images_upright" / "query/night/other/IMG_000.jpg")
    path = tmp_path / "queries" / "night_time_queries_with_intrinsics.txt"
    first = path.read_text().splitlines(keepends=True)[0]
    path.write_text(path.read_text() + first.replace("nexus5x", "other"))
    both = r"query/night/(nexus5x|other)/IMG_000.jpg and .*query/night/(nexus5x|other)/IMG_000.jpg share the submission name"
    with pytest.raises(DatasetError, match=both):
        load_aachen(tmp_path)
    (tmp_path / "ground_truth" / "night.txt").unlink()
    with pytest.raises(DatasetError, match=both):
        load_aachen(tmp_path)


# ---------------------------------------------------------------- RobotCar layout


def test_robotcar_image_outside_camera_folders_is_named(tmp_path):
    write_robotcar(tmp_path)
    write_image(tmp_path / "images" / "night" / "front" / "1.jpg")
    write_image(tmp_path / "images" / "snow" / "2.jpg")
    with pytest.raises(DatasetError, match=r"2 images are in no left/rear/right camera folder, so they have no intrinsics "
                                           r"\(night/front/1.jpg, snow/2.jpg\)"):
        load_dataset("robotcar", "robotcar", tmp_path)


def test_robotcar_ground_truth_names_only_queries_or_training_images(tmp_path):
    written = write_robotcar(tmp_path)
    poses = {"/".join(n.split("/")[1:]): Pose.from_qvec((1, 0, 0, 0), (i, 0, 0)) for i, n in enumerate(written["test"]["night"])}
    train = "/".join(written["train"]["night"][0].split("/")[1:])
    write_poses({**poses, train: Pose.from_qvec((1, 0, 0, 0), (9, 0, 0))}, tmp_path / "ground_truth" / "night.txt")
    assert load_dataset("robotcar", "robotcar", tmp_path).has_ground_truth("night")
    write_poses({**poses, "left/123.jpg": Pose.from_qvec((1, 0, 0, 0), (9, 0, 0))}, tmp_path / "ground_truth" / "night.txt")
    with pytest.raises(DatasetError, match=r"night.txt: 1 poses name no night query \(left/123.jpg\)"):
        load_dataset("robotcar", "robotcar", tmp_path)


# ---------------------------------------------------------------- synthetic dataset


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return generate(tmp_path_factory.mktemp("synthetic") / "demo",
                    {"preset": "tiny", "num_reference": 3, "num_day_queries": 1, "num_night_queries": 2, "texture_px_per_m": 24})


def test_synthetic_dataset_passes_and_damage_is_named(synthetic, tmp_path):
    ds = load_dataset("demo", "synthetic", synthetic, ["night"])
    assert ds.has_ground_truth("night") and len(ds.queries["night"]) == 2
    root = shutil.copytree(synthetic, tmp_path / "demo")
    night = sorted((root / "images_upright" / "query" / "night").rglob("*.jpg"))
    night[0].unlink()
    with pytest.raises(DatasetError, match=rf"1 of 2 listed queries have no image .*{night[0].name}"):
        load_dataset("demo", "synthetic", root, ["night"])
    shutil.copy(night[1], night[0])
    gt = root / "ground_truth" / "night.txt"
    lines = gt.read_text().splitlines()
    lines[1] = lines[1].split()[0] + " 0 0 0 0 1 2 3"
    gt.write_text("\n".join(lines) + "\n")
    with pytest.raises(PoseFileError, match=r"night.txt:2: zero pose values"):
        load_dataset("demo", "synthetic", root, ["night"])


# ---------------------------------------------------------------- quaternions of pose files


@pytest.fixture
def warnings_of_adaptloc():
    """Records of the project's logger (it does not propagate to pytest's caplog)."""
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("adaptloc")
    logger.addHandler(handler)
    yield records
    logger.removeHandler(handler)


def test_quaternion_slightly_off_is_normalised_with_a_warning(tmp_path, warnings_of_adaptloc):
    path = tmp_path / "poses.txt"
    path.write_text("a.jpg 1 0 0 0 1 2 3\nb.jpg 0.7075 0 0.7075 0 1 2 3\n")
    poses = read_poses(path)
    np.testing.assert_allclose(poses["b.jpg"].R, Pose.from_qvec((1, 0, 1, 0), (0, 0, 0)).R, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(poses["b.jpg"].qvec), 1)
    [record] = warnings_of_adaptloc
    assert record.levelno == logging.WARNING
    assert f"{path}: 1 quaternions are not of unit norm (line 2: 1.000556" in record.getMessage()
    path.write_text("a.jpg 1 0 0 0 1 2 3\nb.jpg 0.7071068 0 0.7071068 0 1 2 3\n")
    read_poses(path)
    assert len(warnings_of_adaptloc) == 1  # rounding to 7 digits is no reason to warn


@pytest.mark.parametrize("values, message", [
    ("0 0 0 0 1 2 3", r"poses.txt:2: zero pose values"),
    ("nan 0 0 0 1 2 3", r"poses.txt:2: non-finite pose values"),
    ("1 0 0 0 inf 2 3", r"poses.txt:2: non-finite pose values"),
    ("2 0 0 0 1 2 3", r"poses.txt:2: quaternion of norm 2 .* is no rotation"),
])
def test_bad_quaternion_is_an_error_naming_file_and_line(tmp_path, values, message):
    path = tmp_path / "poses.txt"
    path.write_text(f"a.jpg 1 0 0 0 1 2 3\nb.jpg {values}\n")
    with pytest.raises(PoseFileError, match=message):
        read_poses(path)
