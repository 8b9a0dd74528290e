"""A place of one's own (dataset type colmap): the adapter's layout and errors, mapping
from scratch on real photographs, a real COLMAP model used as given, the inlier report,
and the DAG."""
import os

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from adaptloc import stages
from adaptloc.datasets import DatasetError, load_dataset
from adaptloc.datasets.base import View
from adaptloc.datasets.manifest import manifest_files
from adaptloc.io.colmap import read_model, write_views_model
from adaptloc.registration import TooFewImagesError, check_enough_kept
from adaptloc.splits import make_split

from .conftest import shared_data
from .fixtures import CAMERA, pipeline_options, random_pose
from .workflow import snakemake, write_config


def photo(path, size=(96, 72), seed=0):
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(path)


def write_place(root, n_reference=3, n_night=2, size=(96, 72)):
    for i in range(n_reference):
        photo(root / "reference" / ("sub" if i % 2 else "") / f"r{i}.jpg", size, i)
    for i in range(n_night):
        photo(root / "night" / f"n{i}.jpg", size, 100 + i)
    return root


def place(root, model=None, cameras=None, **kw):
    return load_dataset("place", "colmap", root, ["night"], model=model, cameras=cameras or {}, **kw)


def link_place(tmp_path, reference, night=None, model=None):
    """A place laid out from real folders by symbolic links (nothing is copied)."""
    root = tmp_path / "place"
    root.mkdir()
    os.symlink(reference, root / "reference")
    if model is not None:
        os.symlink(model, root / "reference_model")
    if night is not None:
        os.symlink(night, root / "night")
    else:  # a target condition is required: one reference photo stands in
        (root / "night").mkdir()
        first = sorted(reference.iterdir())[0]
        os.symlink(first, root / "night" / first.name)
    return root


# Layout, cameras, errors ----------------------------------------------------------------------

def test_layout_without_a_model_lists_images_with_their_cameras(tmp_path):
    write_place(tmp_path)
    ds = place(tmp_path, cameras={"night": "PINHOLE 96 72 80 80 48 36"})
    assert [v.name for v in ds.references] == ["reference/r0.jpg", "reference/r2.jpg", "reference/sub/r1.jpg"]
    assert all(v.pose is None for v in ds.references)
    assert ds.references[0].camera.model == "SIMPLE_RADIAL"
    assert ds.references[0].camera.params[0] == pytest.approx(1.2 * 96)  # no EXIF: COLMAP's prior
    assert ds.camera_sources["reference/r0.jpg"].startswith("no EXIF")
    assert ds.camera_sources["night/n0.jpg"] == "config: night"
    assert ds.queries["night"][0].camera.params == (80, 80, 48, 36)
    assert ds.submission_name("night/sub/a.jpg") == "sub/a.jpg"
    parts = manifest_files("colmap", tmp_path)
    assert "reference/sub/r1.jpg" in parts["reference"] and parts["queries"] == ["night/n0.jpg", "night/n1.jpg"]


def test_two_conditions_whose_photos_share_a_name_stop_with_both_files(tmp_path):
    """Submission names drop the condition folder: night/n0.jpg and dusk/n0.jpg would both
    be n0.jpg, one pose overwriting the other in evaluation and in the online stream."""
    write_place(tmp_path)
    photo(tmp_path / "dusk" / "n0.jpg", seed=7)
    with pytest.raises(DatasetError, match=r"dusk/n0.jpg and .*night/n0.jpg share the submission name 'n0.jpg'|"
                                           r"night/n0.jpg and .*dusk/n0.jpg share the submission name 'n0.jpg'"):
        place(tmp_path)
    (tmp_path / "dusk" / "n0.jpg").rename(tmp_path / "dusk" / "d0.jpg")
    assert place(tmp_path).submission_name("dusk/d0.jpg") == "d0.jpg"


def test_photos_of_one_camera_share_their_intrinsics_in_mapping():
    from adaptloc.camera import Camera
    from adaptloc.mapping import camera_key

    phone, other = (Camera.from_tokens(line.split()) for line in ("SIMPLE_RADIAL 96 72 115.2 48 36 0", "SIMPLE_RADIAL 72 96 115.2 36 48 0"))
    a, b = View("reference/a.jpg", phone), View("reference/b.jpg", phone)
    exif = "EXIF: Apple iPhone 12"
    assert camera_key(a, exif, True) == camera_key(b, exif, True)
    assert camera_key(a, exif, True) != camera_key(View("reference/sub/c.jpg", phone), exif, True)  # another folder
    assert camera_key(a, exif, True) != camera_key(View("reference/d.jpg", other), exif, True)  # another size
    assert camera_key(a, exif, True) != camera_key(b, "EXIF: Google Pixel 7", True)  # another camera, the same focal
    assert camera_key(a, exif, False) != camera_key(b, exif, False)  # one camera per photo, when asked
    assert camera_key(a, "config: reference", False) == camera_key(b, "config: reference", False)


def test_photos_without_exif_of_one_size_do_not_share_intrinsics():
    """A messenger's or a web page's copies (no EXIF) of one size may come from any camera."""
    from adaptloc.camera import Camera
    from adaptloc.datasets.colmap import NO_EXIF
    from adaptloc.mapping import camera_key

    phone = Camera.from_tokens("SIMPLE_RADIAL 96 72 115.2 48 36 0".split())
    a, b = View("reference/a.jpg", phone), View("reference/b.jpg", phone)
    assert camera_key(a, NO_EXIF, True) != camera_key(b, NO_EXIF, True)


def test_too_few_reference_images_names_the_folder(tmp_path):
    write_place(tmp_path, n_reference=2)
    with pytest.raises(DatasetError, match=r"reference: 2 images; a map needs at least 3 overlapping photos"):
        place(tmp_path)


def test_missing_target_folder_and_wrong_camera_size_are_named(tmp_path):
    write_place(tmp_path, n_night=0)
    with pytest.raises(DatasetError, match=r"no images for target conditions \['night'\]"):
        place(tmp_path)
    photo(tmp_path / "night" / "n0.jpg")
    with pytest.raises(DatasetError, match=r"n0.jpg is 96×72 but config.yaml: datasets.\*.cameras\['night'\] is 640×480"):
        place(tmp_path, cameras={"night": "PINHOLE 640 480 500 500 320 240"})


def test_model_whose_images_are_missing_names_the_model_and_the_images(tmp_path):
    root = shared_data("maupertuis_colmap")
    (tmp_path / "reference").mkdir()
    for name in ("00.jpg", "01.jpg", "02.jpg"):  # 03.jpg of the model is not there
        os.symlink(root / "images" / name, tmp_path / "reference" / name)
    os.symlink(root / "reconstruction", tmp_path / "reference_model")
    photo(tmp_path / "night" / "n0.jpg")
    with pytest.raises(DatasetError, match=r"reference_model: 1 of 4 model images are missing under .*reference \(reference/03.jpg\)"):
        place(tmp_path, model=tmp_path / "reference_model")


def test_images_of_which_no_pair_matches_stop_mapping_with_the_folder(tmp_path):
    write_place(tmp_path, n_reference=3, size=(200, 150))  # independent noise: nothing to match
    ds = dict(name="place", type="colmap", root=str(tmp_path), target_conditions=["night"], model=None, cameras={})
    stages.reference_features(dataset=ds, backbone="sift", options=pipeline_options("backbones")["sift"], device="cpu",
                              threads=1, shard=None, output=tmp_path / "f.h5")
    stages.mapping_pairs(dataset=ds, features=tmp_path / "f.h5", options=pipeline_options("mapping"), output=tmp_path / "p.txt")
    stages.mapping_matches(features=tmp_path / "f.h5", pairs=tmp_path / "p.txt",
                           max_keypoints=pipeline_options("mapping")["max_keypoints"], device="cpu", threads=1,
                           output=tmp_path / "m.h5")
    with pytest.raises(DatasetError, match=r"reference: no pair of its 3 images matches"):
        stages.mapping(dataset=ds, features=tmp_path / "f.h5", matches=tmp_path / "m.h5", pairs=tmp_path / "p.txt",
                       options=pipeline_options("mapping"), output=tmp_path / "mapped")
    assert not (tmp_path / "mapped").exists() and not (tmp_path / "mapped.tmp").exists()


def test_few_target_images_are_all_test_queries_and_adaptation_says_what_it_needs(tmp_path, caplog):
    write_place(tmp_path, n_night=2)
    split = make_split(place(tmp_path), n_train=20, n_val=16, seed=0)
    night = split[split.condition == "night"]
    assert set(night.split) == {"test"} and len(night) == 2
    assert "adaptation needs at least 37 images of night" in caplog.text
    with pytest.raises(TooFewImagesError, match=r"drew no training images.*min_train_images = 5"):
        check_enough_kept([], 5, tmp_path / "registration.h5")


def test_a_reconstruction_in_pieces_keeps_the_largest_and_names_the_rest(tmp_path, caplog):
    """A scene that falls apart gives pycolmap several models: the largest is the map, and
    every image outside it (in a smaller model or in none) is named as unregistered."""
    import pycolmap

    from adaptloc.mapping import largest_reconstruction

    rng = np.random.default_rng(0)
    big, small = ["a/1.jpg", "a/2.jpg", "a/3.jpg", "a/4.jpg"], ["a/4.jpg", "b/1.jpg", "b/2.jpg"]  # a/4 in both
    models = {k: pycolmap.Reconstruction(str(write_views_model([View(n, CAMERA, random_pose(rng)) for n in names], tmp_path / str(k))))
              for k, names in enumerate([small, big])}
    with caplog.at_level("WARNING", logger="adaptloc"):
        rec, registered, unregistered = largest_reconstruction(models, big + ["b/1.jpg", "b/2.jpg", "c/never.jpg"])
    assert rec.num_reg_images() == 4 and registered == set(big)
    assert unregistered == ["b/1.jpg", "b/2.jpg", "c/never.jpg"]
    assert "reconstruction 2 of 2 (3 images) is not used; its 2 images outside the largest count as unregistered: " \
           "b/1.jpg, b/2.jpg" in caplog.text


# Real photographs ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sacre_coeur(tmp_path_factory):
    """The ten day photos mapped from scratch on our SIFT, the learned (XFeat) map
    triangulated from those poses, and the real night photo localized by pretrained XFeat."""
    data = shared_data("sacre_coeur_hloc")
    tmp = tmp_path_factory.mktemp("sacre_coeur")
    root = link_place(tmp, data / "mapping", night=data / "query")
    out = tmp / "results"
    unposed = dict(name="place", type="colmap", root=str(root), target_conditions=["night"], model=None, cameras={})
    sift, xfeat = pipeline_options("backbones")["sift"], pipeline_options("backbones")["xfeat"]
    stages.reference_features(dataset=unposed, backbone="sift", options=sift, device="cpu", threads=2, shard=None,
                              output=out / "sift-mapping.h5")
    stages.mapping_pairs(dataset=unposed, features=out / "sift-mapping.h5", options=pipeline_options("mapping"),
                         output=out / "mapping.txt")
    stages.mapping_matches(features=out / "sift-mapping.h5", pairs=out / "mapping.txt",
                           max_keypoints=pipeline_options("mapping")["max_keypoints"], device="cpu", threads=2,
                           output=out / "sift-mapping-matches.h5")
    stages.mapping(dataset=unposed, features=out / "sift-mapping.h5", matches=out / "sift-mapping-matches.h5",
                   pairs=out / "mapping.txt", options=pipeline_options("mapping"), output=out / "mapped")
    ds = unposed | dict(model=str(out / "mapped"))
    stages.reference_features(dataset=ds, backbone="xfeat", options=xfeat, device="cpu", threads=2, shard=None, output=out / "db.h5")
    stages.reference_pairs(dataset=ds, options=pipeline_options("pairs"), output=out / "db.txt")
    stages.reference_matches(features=out / "db.h5", pairs=out / "db.txt", backbone="xfeat", min_similarity=None, device="cpu",
                             threads=2, shard=None, output=out / "db-matches.h5")
    stages.reference_model(dataset=ds, features=out / "db.h5", matches=out / "db-matches.h5", pairs=out / "db.txt",
                           options=pipeline_options("sfm"), output=out / "xfeat")
    stages.split(dataset=ds, options=pipeline_options("datasets")["demo"]["split"], output=out / "splits.csv")
    stages.query_features(dataset=ds, split=out / "splits.csv", backbone="xfeat", options=xfeat, device="cpu", threads=2,
                          shard=None, output=out / "queries.h5")
    refs = [v.name for v in load_dataset(**ds).references]
    (out / "queries.txt").write_text("".join(f"night/night.jpg {r}\n" for r in refs))  # every reference: 10 photos
    localization = pipeline_options("localization")
    stages.query_matches(queries=out / "queries.h5", db=out / "db.h5", model=out / "xfeat", pairs=out / "queries.txt",
                         split=out / "splits.csv", splits=["test"], num_pairs=localization["num_pairs"], min_similarity=None,
                         map_keypoints_only=False, max_keypoints=None, device="cpu", method="pretrained", matcher="mnn",
                         threads=2, shard=None, output=out / "query-matches.h5")
    stages.localize(dataset=ds, method="pretrained", split=out / "splits.csv", splits=["test"], features=out / "queries.h5",
                    matches=out / "query-matches.h5", pairs=out / "queries.txt", db=out / "db.h5", model=out / "xfeat",
                    options=localization, shard=None, poses=out / "poses.txt", log=out / "localization.h5")
    min_inliers = pipeline_options("registration")["min_inliers"]
    stages.report_inliers(dataset=ds, logs={"pretrained": out / "localization.h5"}, split=out / "splits.csv",
                          min_inliers=min_inliers, table=out / "inliers.csv", markdown=out / "inliers.md",
                          figure=out / "inliers.png")
    return out


def test_sacre_coeur_all_ten_photos_are_mapped_from_scratch(sacre_coeur):
    rec = read_model(sacre_coeur / "mapped")
    assert sorted(i.name for i in rec.images.values()) == sorted(p.name for p in shared_data("sacre_coeur_hloc").joinpath("mapping").iterdir())
    assert rec.num_points3D() > 500 and rec.compute_mean_reprojection_error() < 1.5
    assert read_model(sacre_coeur / "xfeat").num_reg_images() == 10  # the learned map from those poses


def test_sacre_coeur_mapped_and_aligned_to_positions_puts_its_cameras_there(sacre_coeur, tmp_path):
    """The real mapped model against positions that are a known similarity of its own
    centres (scale 23.5, rotated, moved: a model in metres elsewhere), one of them 30 m off:
    the aligned centres lie at the positions, the bad one named and left out."""
    from adaptloc.alignment import align_model
    from adaptloc.geometry import qvec_to_rotmat

    rec = read_model(sacre_coeur / "mapped")
    own = {im.name: im.projection_center() for im in rec.images.values()}
    R = qvec_to_rotmat(np.array([0.9, 0.1, -0.3, 0.3]) / np.linalg.norm([0.9, 0.1, -0.3, 0.3]))
    world = {n: 23.5 * R @ c + np.array([412.0, -37.0, 8.0]) for n, c in own.items()}
    bad = sorted(world)[4]
    given = dict(world, **{bad: world[bad] + np.array([30.0, 0.0, 0.0])})
    align_model(sacre_coeur / "mapped", given, tmp_path / "aligned", tmp_path / "alignment.csv", max_error=1.0,
                source="positions.txt")
    got = {im.name: im.projection_center() for im in read_model(tmp_path / "aligned").images.values()}
    extent = np.ptp(np.array(list(world.values())), axis=0).max()
    assert max(np.linalg.norm(got[n] - world[n]) for n in world) < 1e-3 * extent
    report = pd.read_csv(tmp_path / "alignment.csv")
    assert report.set_index("name").inlier.to_dict() == {n: n != bad for n in world}


def test_sacre_coeur_night_photo_is_localized_with_its_inliers_reported(sacre_coeur):
    poses = (sacre_coeur / "poses.txt").read_text().split()
    assert poses[0] == "night.jpg" and len(poses) == 8
    inliers = pd.read_csv(sacre_coeur / "inliers.csv")
    assert inliers.name.tolist() == ["night.jpg"] and inliers.method.tolist() == ["pretrained"]
    assert inliers.num_inliers[0] >= 30 and inliers.confident[0]  # 63 measured (docs/results.md, "Own place")
    assert "| night | pretrained | 1 |" in (sacre_coeur / "inliers.md").read_text()
    assert (sacre_coeur / "inliers.png").read_bytes()[:4] == b"\x89PNG"


def test_sacre_coeur_model_in_its_own_units_gives_the_same_pairs_and_poses_at_any_scale(sacre_coeur, tmp_path):
    """The mapped (unaligned) model and its learned map scaled by 0.01 and by 100: with the
    metres read from the model's scale (adaptloc.scale) the reference pairs are the same and
    the night photo's pose the same but for the scale; read as metres, they are not."""
    import pycolmap

    from adaptloc.io.poses import read_poses
    from adaptloc.scale import median_depth

    root, localization = sacre_coeur.parent / "place", pipeline_options("localization")
    got = {}
    for scale in (1.0, 0.01, 100.0):
        out = tmp_path / f"x{scale:g}"
        for name in ("mapped", "xfeat"):
            rec = read_model(sacre_coeur / name)
            rec.transform(pycolmap.Sim3d(scale, pycolmap.Rotation3d(), np.zeros(3)))
            (out / name).mkdir(parents=True)
            rec.write(str(out / name))
        metres = dict(name="place", type="colmap", root=str(root), target_conditions=["night"], model=str(out / "mapped"),
                      cameras={})
        ds = metres | dict(metric=False, assumed_median_depth=10.0)
        stages.reference_pairs(dataset=ds, options=pipeline_options("pairs"), output=out / "db.txt")
        stages.reference_pairs(dataset=metres, options=pipeline_options("pairs"), output=out / "db-metres.txt")
        stages.localize(dataset=ds, method="pretrained", split=sacre_coeur / "splits.csv", splits=["test"],
                        features=sacre_coeur / "queries.h5", matches=sacre_coeur / "query-matches.h5",
                        pairs=sacre_coeur / "queries.txt", db=sacre_coeur / "db.h5", model=out / "xfeat",
                        options=localization, shard=None, poses=out / "poses.txt", log=out / "localization.h5")
        got[scale] = dict(depth=median_depth(out / "mapped"), pairs=(out / "db.txt").read_text(),
                          metres=(out / "db-metres.txt").read_text(), pose=read_poses(out / "poses.txt")["night.jpg"])
    one = got[1.0]
    for scale in (0.01, 100.0):
        assert got[scale]["depth"] == pytest.approx(scale * one["depth"], rel=1e-9)
        assert got[scale]["pairs"] == one["pairs"]
        assert np.linalg.norm(got[scale]["pose"].center - scale * one["pose"].center) < 1e-6 * scale * one["depth"]
        assert np.allclose(got[scale]["pose"].R, one["pose"].R, atol=1e-6)
    assert got[100.0]["metres"] != one["metres"]  # depth_range read as metres picks other pairs


def test_maupertuis_model_is_used_unchanged_and_its_map_triangulated(tmp_path):
    data = shared_data("maupertuis_colmap")
    root = link_place(tmp_path, data / "images", model=data / "reconstruction")
    ds = dict(name="place", type="colmap", root=str(root), target_conditions=["night"], model=str(root / "reference_model"),
              cameras={})
    dataset = load_dataset(**ds)
    truth = read_model(data / "reconstruction")
    assert len(dataset.references) == 4
    for image in truth.images.values():
        view = dataset.view(f"reference/{image.name}")
        cam_from_world = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        assert np.allclose(view.pose.R, cam_from_world.rotation.matrix()) and np.allclose(view.pose.t, cam_from_world.translation)
        assert view.camera.model == "SIMPLE_PINHOLE" and view.camera.params == pytest.approx((1847.53, 959.5, 539.5))
        assert dataset.camera_sources[view.name] == "model"
    xfeat = pipeline_options("backbones")["xfeat"]
    stages.reference_features(dataset=ds, backbone="xfeat", options=xfeat, device="cpu", threads=2, shard=None, output=tmp_path / "db.h5")
    stages.reference_pairs(dataset=ds, options=pipeline_options("pairs"), output=tmp_path / "db.txt")
    stages.reference_matches(features=tmp_path / "db.h5", pairs=tmp_path / "db.txt", backbone="xfeat", min_similarity=None,
                             device="cpu", threads=2, shard=None, output=tmp_path / "m.h5")
    stages.reference_model(dataset=ds, features=tmp_path / "db.h5", matches=tmp_path / "m.h5", pairs=tmp_path / "db.txt",
                           options=pipeline_options("sfm", min_points=50), output=tmp_path / "xfeat")
    rec = read_model(tmp_path / "xfeat")
    assert rec.num_reg_images() == 4 and rec.num_points3D() >= 50  # 77 measured: heavily compressed aerial photos
    for image in rec.images.values():  # poses and intrinsics as the model gave them (names as the dataset's)
        view = dataset.view(image.name)
        assert np.allclose(image.cam_from_world().translation, view.pose.t)
        assert tuple(rec.cameras[image.camera_id].params) == pytest.approx(view.camera.params)


def test_a_user_model_must_hold_every_reference_image(tmp_path):
    data = shared_data("maupertuis_colmap")
    root = link_place(tmp_path, data / "images", model=data / "reconstruction")
    os.unlink(root / "reference")
    (root / "reference").mkdir()
    for p in (data / "images").iterdir():
        os.symlink(p, root / "reference" / p.name)
    photo(root / "reference" / "extra.jpg")
    with pytest.raises(DatasetError, match=r"1 images are not in .*reference_model \(reference/extra.jpg\)"):
        place(root, model=root / "reference_model")


# The DAG ---------------------------------------------------------------------------------------

def test_dry_run_of_a_place_maps_it_first_unless_it_has_a_model(tmp_path):
    write_place(tmp_path / "datasets" / "place")
    cfg = write_config(tmp_path / "config.yaml", {"datasets": {"place": {"type": "colmap", "root": "datasets/place"}}})
    r = snakemake(tmp_path, cfg, "results/place/report/inliers.md", "results/place/recall.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    for rule in ("reference_features", "mapping_pairs", "mapping_matches", "mapping", "sfm", "localize", "report_inliers"):
        assert f"rule {rule}:" in out
    assert out.count("rule mapping:") == 1 and "results/place/sfm/mapped" in out
    # SIFT is extracted once: mapping and the registration map read the same file.
    assert out.count("output: results/place/features/sift-db.h5") == 1 and "features/sift-mapping.h5" not in out
    # With the references' positions the mapped model is aligned to the world, and every later stage reads that one.
    (tmp_path / "positions.txt").write_text("r0.jpg 0 0 0\nr2.jpg 5 0 0\nsub/r1.jpg 0 5 0\n")
    aligned = write_config(tmp_path / "aligned.yaml", {"datasets": {"place": {
        "type": "colmap", "root": "datasets/place", "positions": str(tmp_path / "positions.txt")}}})
    r = snakemake(tmp_path, aligned, "results/place/recall.csv")
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert out.count("rule align_model:") == 1 and "input: results/place/manifest/reference.csv, results/place/sfm/mapped" in out
    sfm_inputs = out.split("rule sfm:")[1].split("output:")[0]
    assert "results/place/sfm/aligned" in sfm_inputs and "results/place/sfm/mapped" not in sfm_inputs
    # With a model of its own the place is not mapped.
    views = [View(v.name.split("/", 1)[1], v.camera, random_pose(np.random.default_rng(i)))
             for i, v in enumerate(place(tmp_path / "datasets" / "place").references)]
    write_views_model(views, tmp_path / "datasets" / "place" / "reference_model")
    r = snakemake(tmp_path, cfg, "results/place/report/inliers.md")
    assert r.returncode == 0, r.stderr
    assert "rule mapping" not in r.stdout + r.stderr and "rule sfm:" in r.stdout + r.stderr


def test_a_model_of_ones_own_is_aligned_to_positions_and_in_metres_only_when_said(tmp_path):
    """Positions align one's own reference_model/ as they align a mapped one; without them
    the model is in its own units (as COLMAP's mapper leaves it) unless the config says
    it is in metres."""
    root = tmp_path / "datasets" / "place"
    write_place(root)
    views = [View(v.name.split("/", 1)[1], v.camera, random_pose(np.random.default_rng(i)))
             for i, v in enumerate(place(root).references)]
    write_views_model(views, root / "reference_model")
    (tmp_path / "positions.txt").write_text("r0.jpg 0 0 0\nr2.jpg 50 0 0\nsub/r1.jpg 0 50 0\n")
    own = {"type": "colmap", "root": "datasets/place"}
    aligned = write_config(tmp_path / "aligned.yaml", {"datasets": {"place": dict(own, positions=str(tmp_path / "positions.txt"))}})
    r = snakemake(tmp_path, aligned, "results/place/recall.csv")
    out = r.stdout + r.stderr
    assert "input: results/place/manifest/reference.csv, datasets/place/reference_model" in out, out[-3000:]
    assert "results/place/sfm/aligned" in out.split("rule sfm:")[1].split("output:")[0] and "rule mapping:" not in out
    unknown = snakemake(tmp_path, write_config(tmp_path / "own.yaml", {"datasets": {"place": own}}), "results/place/recall.csv")
    assert unknown.returncode == 0 and "model is in its own frame and units" in unknown.stdout + unknown.stderr
    metres = write_config(tmp_path / "metres.yaml", {"datasets": {"place": dict(own, reference_model_in_metres=True)}})
    r = snakemake(tmp_path, metres, "results/place/recall.csv")
    assert r.returncode == 0 and "own frame and units" not in r.stdout + r.stderr and "rule align_model" not in r.stdout
    both = write_config(tmp_path / "both.yaml", {"datasets": {"place": dict(own, reference_model_in_metres=True, positions="exif")}})
    r = snakemake(tmp_path, both, "results/place/recall.csv")
    assert r.returncode != 0 and "give one of the two" in r.stdout + r.stderr


def test_ground_truth_beside_exif_positions_needs_the_frame_it_is_in(tmp_path):
    root = tmp_path / "datasets" / "place"
    write_place(root)
    (root / "ground_truth").mkdir()
    (root / "ground_truth" / "night.txt").write_text("n0.jpg 1 0 0 0 0 0 0\n")
    exif = {"type": "colmap", "root": "datasets/place", "positions": "exif"}
    r = snakemake(tmp_path, write_config(tmp_path / "exif.yaml", {"datasets": {"place": exif}}), "results/place/recall.csv")
    out = r.stdout + r.stderr
    assert r.returncode != 0 and "datasets.place.enu_origin" in out and "no ground truth can be written" in out
    framed = write_config(tmp_path / "framed.yaml", {"datasets": {"place": dict(exif, enu_origin=[48.85, 2.35, 35.0])}})
    assert snakemake(tmp_path, framed, "results/place/recall.csv").returncode == 0


def test_an_assumed_median_depth_says_what_a_wrong_one_does(monkeypatch, caplog):
    """An unaligned model's metres come from mapping.unaligned_median_depth: the log says
    what a place of another depth gets (an indoor place, a landmark)."""
    from adaptloc import scale

    monkeypatch.setattr(scale, "median_depth", lambda model: 42.0)
    with caplog.at_level("INFO", logger="adaptloc"):
        assert scale.units_per_metre("mapped", 10.0) == pytest.approx(4.2)
    assert "taken as 10 m" in caplog.text and "indoor place of 3 m the agreement of 0.5 m acts as 0.15 m" in caplog.text
    assert "landmark of 100 m as 5 m" in caplog.text
