"""The embedded synthetic benchmark: geometry, ground truth, layout, determinism, options."""
import numpy as np  # noqa: I001  (before pycolmap: docs/design.md, "Dependencies")

import hashlib
import json
import runpy
from pathlib import Path
from types import SimpleNamespace

import cv2
import pytest
import yaml

from adaptloc.camera import Camera
from adaptloc.datasets.synthetic import conditions as cd
from adaptloc.datasets.synthetic import generate, json_schema, render as rd, resolve
from adaptloc.datasets.synthetic.options import schema_yaml
from adaptloc.datasets.synthetic.scene import build_scene
from adaptloc.geometry import Pose
from adaptloc.io.poses import read_poses

REPO = Path(__file__).resolve().parents[1]
SMALL = {"preset": "tiny", "num_reference": 3, "num_day_queries": 1, "num_night_queries": 2, "texture_px_per_m": 24}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = generate(tmp_path_factory.mktemp("synthetic") / "demo", {"preset": "tiny", "seed": 3})
    meta = json.loads((root / "scene.json").read_text())
    return root, meta


@pytest.fixture(scope="module")
def tiny_scene(tiny):
    """The scene the tiny dataset was rendered from, rebuilt from its options."""
    opts = resolve(tiny[1]["options"])
    return build_scene(np.random.default_rng([opts["seed"], 0]), np.random.default_rng([opts["seed"], 1]), opts)


def _views(meta):
    return {v["name"]: (Camera.from_tokens(v["camera"].split()), Pose.from_qvec(v["qvec"], v["tvec"]), v)
            for v in meta["views"]}


def _depth(root, name):
    return np.load(root / "depth" / Path(name).with_suffix(".npy"))


def _image(root, name):
    return cv2.imread(str(root / "images_upright" / name))[..., ::-1]


def test_layout(tiny):
    root, meta = tiny
    views = _views(meta)
    assert len([n for n in views if n.startswith("db/")]) == 16
    for cond, n in (("day", 4), ("night", 12)):
        lines = (root / "queries" / f"{cond}_time_queries_with_intrinsics.txt").read_text().splitlines()
        assert len(lines) == n
        for line in lines:
            name, *tokens = line.split()
            assert name.startswith(f"query/{cond}/synthphone/{cond}_") and name.endswith(".jpg")
            assert Camera.from_tokens(tokens) == views[name][0]
            assert (root / "images_upright" / name).is_file() and (root / "depth" / Path(name).with_suffix(".npy")).is_file()
            img = _image(root, name)
            assert img.shape == (240, 320, 3)
        assert set(read_poses(root / "ground_truth" / f"{cond}.txt")) == {line.split()[0].split("/")[-1] for line in lines}
    d = _depth(root, "db/0001.jpg")
    assert d.dtype == np.float32 and d.shape == (240, 320) and (d >= 0).all() and (d > 0).mean() > 0.5
    assert not list(root.parent.glob(".*partial*")), "temporary folder left behind"


def _backproject(camera, pose, xy, z):
    m = np.c_[xy, np.ones(len(xy))] @ np.linalg.inv(camera.K()).T
    return (m * z[:, None] - pose.t) @ pose.R


def _project(camera, pose, X):
    Xc = pose.transform(X)
    uv = Xc @ camera.K().T
    return uv[:, :2] / uv[:, 2:], Xc[:, 2]


def _bilinear(img, xy):
    """Sample img (H, W[, C]) at COLMAP image coordinates (pixel centres at +0.5)."""
    x, y = xy[:, 0] - 0.5, xy[:, 1] - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    if img.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    return ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
            + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)


def _best_pair(views, a):
    """The day view closest to `a` in position and viewing direction."""
    ca = np.array(views[a][2]["center"])
    fa = views[a][1].R[2]
    score = lambda b: np.linalg.norm(np.array(views[b][2]["center"]) - ca) - 5 * (views[b][1].R[2] @ fa)  # noqa: E731
    return min((b for b in views if b != a and views[b][2]["condition"] == "day"), key=score)


def _albedo(scene, camera, pose):
    """Grey texture albedo (H, W) of a view, without lighting."""
    s, _, _ = rd.cast(scene, camera, pose)
    return rd.resolve(s, s.albedo, camera.width, camera.height).mean(2)


@pytest.mark.parametrize("a", ["db/0001.jpg", "db/0002.jpg", "query/night/synthphone/night_0001.jpg"])
def test_reprojection_through_depth(tiny, tiny_scene, a):
    """A surface point seen in view A (its depth) lands where poses and intrinsics say in view B."""
    root, meta = tiny
    views = _views(meta)
    b = _best_pair(views, a)
    (cam_a, pose_a, _), (cam_b, pose_b, _) = views[a], views[b]
    da, db = _depth(root, a), _depth(root, b)
    ys, xs = np.nonzero(da > 0)
    xy_a = np.c_[xs, ys] + 0.5
    X = _backproject(cam_a, pose_a, xy_a, da[ys, xs].astype(np.float64))
    xy_b, z_b = _project(cam_b, pose_b, X)
    inside = (z_b > 0.1) & (xy_b[:, 0] > 1) & (xy_b[:, 0] < cam_b.width - 1) & (xy_b[:, 1] > 1) & (xy_b[:, 1] < cam_b.height - 1)
    assert inside.sum() > 500, f"{a} and {b} share too little"
    xy_b, z_b, X, xy_a = xy_b[inside], z_b[inside], X[inside], xy_a[inside]
    # B's depth there: inverse depth is affine in the image on a plane, so interpolate 1/z
    x0, y0 = np.floor(xy_b[:, 0] - 0.5).astype(int), np.floor(xy_b[:, 1] - 0.5).astype(int)
    quad = np.stack([db[y0, x0], db[y0, x0 + 1], db[y0 + 1, x0], db[y0 + 1, x0 + 1]], 1)
    iq = 1 / np.maximum(quad, 1e-6)  # on one plane 1/z is affine in the image: the 2×2 cell's twist vanishes
    same_plane = (quad > 0).all(1) & (np.abs(iq[:, 0] + iq[:, 3] - iq[:, 1] - iq[:, 2]) < 1e-5 * iq[:, 0])
    inv = _bilinear(np.where(db > 0, 1 / np.maximum(db, 1e-6), 0), xy_b)
    z_seen = 1 / np.maximum(inv, 1e-9)
    visible = same_plane & (np.abs(z_seen - z_b) < 0.01 * z_b)
    occluded = same_plane & (z_seen < z_b * 0.99)
    assert visible.sum() > 300 and visible.sum() > 3 * occluded.sum() / 2, (visible.sum(), occluded.sum())
    # back through B's depth into A: the cycle closes to well under 0.5 px
    Xb = _backproject(cam_b, pose_b, xy_b[visible], z_seen[visible])
    xy_a2, _ = _project(cam_a, pose_a, Xb)
    err = np.linalg.norm(xy_a2 - xy_a[visible], axis=1)
    assert np.percentile(err, 99) < 0.5, np.percentile(err, [50, 99])
    # the texture agrees: albedo closely, the photographs roughly (other sun, shadows, exposure)
    ia = ((xy_a[visible, 1] - 0.5).astype(int), (xy_a[visible, 0] - 0.5).astype(int))
    va = _albedo(tiny_scene, cam_a, pose_a)[ia]
    vb = _bilinear(_albedo(tiny_scene, cam_b, pose_b), xy_b[visible])
    assert np.corrcoef(va, vb)[0, 1] > 0.9 and np.median(np.abs(va - vb)) < 0.03
    if views[a][2]["condition"] == "day":
        ga, gb = (_image(root, n).astype(np.float32).mean(2) for n in (a, b))
        assert np.corrcoef(ga[ia], _bilinear(gb, xy_b[visible]))[0, 1] > 0.3


def test_ground_truth_poses_render_the_images(tiny, tiny_scene):
    """The poses in ground_truth/*.txt and the intrinsics files reproduce the stored depth."""
    root, meta = tiny
    scene = tiny_scene
    for cond in ("day", "night"):
        gt = read_poses(root / "ground_truth" / f"{cond}.txt")
        line = (root / "queries" / f"{cond}_time_queries_with_intrinsics.txt").read_text().splitlines()[0]
        name, *tokens = line.split()
        camera = Camera.from_tokens(tokens)
        pose = gt[name.split("/")[-1]]
        forms = rd.perspective_forms(scene, camera.K(), pose, camera.width, camera.height)
        _, z = rd.raster(forms, camera.width, camera.height)
        depth = np.where(np.isfinite(z), z, 0).astype(np.float32)
        stored = _depth(root, name)
        # the file holds 10 significant digits: equal up to rounding (and a rare pixel on a silhouette)
        assert (np.abs(depth - stored) > 1e-5 * (1 + stored)).mean() < 1e-3
        assert (depth > 0).sum() == pytest.approx((stored > 0).sum(), abs=5)


def test_colmap_model_reads_back(tiny):
    import pycolmap

    root, meta = tiny
    views = _views(meta)
    rec = pycolmap.Reconstruction(str(root / "3D-models" / "aachen_v_1_1"))
    assert rec.num_reg_images() == 16 and rec.num_points3D() == 0
    for image in rec.images.values():
        camera, pose, _ = views[image.name]
        assert image.name.startswith("db/") and image.has_pose
        np.testing.assert_allclose(image.cam_from_world().matrix(), pose.matrix(), atol=1e-9)
        c = rec.cameras[image.camera_id]
        assert c.model.name == camera.model and (c.width, c.height) == (camera.width, camera.height)
        np.testing.assert_allclose(c.params, camera.params)


def _digest(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def test_deterministic_seeded_and_replaced(tmp_path):
    a = _digest(generate(tmp_path / "a", {**SMALL, "seed": 5, "workers": 1}))
    b = _digest(generate(tmp_path / "b", {**SMALL, "seed": 5, "workers": 2}))
    assert a == b  # byte-identical, whatever the number of render processes
    (tmp_path / "a" / "stale.txt").write_text("x")
    c = _digest(generate(tmp_path / "a", {**SMALL, "seed": 6}))  # regenerating replaces the whole folder
    assert a.keys() == c.keys()
    assert all(a[k] != c[k] for k in a if k.endswith(".jpg"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]  # no temporary folders left


@pytest.mark.parametrize("bad", [{"seed": -1}, {"width": 0}, {"num_reference": 0}, {"poster_photos": ["no_such_photo"]},
                                 {"material_photos": ["eagle"]}, {"preset": "huge"}, {"colour": 1}, {"seed": 1.5},
                                 {"night_lamp_color": [1, 2]}])
def test_bad_options_raise_before_writing(tmp_path, bad):
    with pytest.raises(ValueError):
        generate(tmp_path / "x", {"preset": "tiny", **bad})
    assert list(tmp_path.iterdir()) == []


def _shots(scene, opts, condition, pose, seeds=(1, 2)):
    """The same view and condition parameters photographed with different sensor noise."""
    camera = rd.make_camera(opts["width"], opts["height"], opts["fov_deg"])
    params = cd.sample_params(condition, opts, np.random.default_rng(0), len(scene.lamps))
    return [cd.photograph(scene, camera, pose, dict(params), opts, np.random.default_rng(s))[0].astype(np.float32)
            for s in seeds]


VIEW = rd.look((-2.0, -9.0, 1.6), np.pi / 2 * 3, 0.05, 0.0)  # looking at the south façades of the square


def test_night_is_darker_and_noisier_than_day(tiny, tiny_scene):
    opts = resolve(tiny[1]["options"])
    stats = {}
    for cond in ("day", "night"):
        a, b = _shots(tiny_scene, opts, cond, VIEW)
        # two exposures of one view differ only by sensor noise: relative noise = std(a - b) / √2 / mean
        stats[cond] = (a.mean(), np.std(a - b) / np.sqrt(2) / max(a.mean(), 1))
    assert stats["night"][0] < 0.5 * stats["day"][0]
    assert stats["night"][1] > 2 * stats["day"][1]


def test_the_photon_limited_night_is_darker_and_noisier_than_night(tiny, tiny_scene):
    """Fewer electrons (1,000 at full scale, pools of 15–50 % of daylight at a fixed
    exposure a few percent of day's): a darker image whose shot noise is larger relative
    to its signal."""
    opts = resolve(tiny[1]["options"])
    stats = {}
    for cond in ("night", "lowlight"):
        a, b = _shots(tiny_scene, opts, cond, VIEW)
        stats[cond] = (a.mean(), np.std(a - b) / np.sqrt(2) / max(a.mean(), 1))
    assert stats["lowlight"][0] < stats["night"][0]
    assert stats["lowlight"][1] > 1.2 * stats["night"][1]  # measured 1.45× on this view
    params = cd.sample_params("lowlight", opts, np.random.default_rng(0), len(tiny_scene.lamps))
    assert 0.15 <= params["lamp_daylight"] <= 0.5 and 0.5 <= params["blur_sigma_px"] <= 1.5


def test_a_conditions_images_do_not_depend_on_the_other_conditions_rendered(tmp_path):
    """Each condition after night draws its noise by (condition, number): the
    photon-limited night of a dataset that renders dusk too, or no night (the hard
    benchmark's and the headroom run's), is the same bytes."""
    alone = generate(tmp_path / "alone", {**SMALL, "num_lowlight_queries": 2, "workers": 1})
    mixed = generate(tmp_path / "mixed", {**SMALL, "num_dusk_queries": 2, "num_lowlight_queries": 2, "workers": 1})
    no_night = generate(tmp_path / "no_night", {**SMALL, "num_night_queries": 0, "num_lowlight_queries": 2, "workers": 1})
    assert not (no_night / "images_upright" / "query" / "night").exists()
    for other, folders in ((mixed, ("query/lowlight/synthphone", "query/night/synthphone", "db")),
                           (no_night, ("query/lowlight/synthphone", "query/day/synthphone", "db"))):
        for folder in folders:
            names = sorted(p.name for p in (alone / "images_upright" / folder).iterdir())
            assert names and all((alone / "images_upright" / folder / n).read_bytes() == (other / "images_upright" / folder / n).read_bytes()
                                 for n in names), (other.name, folder)


def test_a_target_condition_the_generator_does_not_render_is_refused():
    from adaptloc.datasets.synthetic import check_target_conditions

    check_target_conditions("demo", ["night", "lowlight"], {"num_lowlight_queries": 10})
    with pytest.raises(ValueError, match=r"renders no condition \['fog'\]; it renders night, dusk, rain, snow, lowlight"):
        check_target_conditions("demo", ["fog"], {})
    with pytest.raises(ValueError, match=r"\['snow'\] are not rendered .*set num_snow_queries above 0 in datasets.demo.synthetic"):
        check_target_conditions("demo", ["night", "snow"], {"preset": "tiny"})


@pytest.mark.parametrize("cond", ["dusk", "rain", "snow", "lowlight"])
def test_optional_conditions_render(tiny, tiny_scene, cond):
    opts = resolve(tiny[1]["options"])
    day, = _shots(tiny_scene, opts, "day", VIEW, seeds=(1,))
    img, = _shots(tiny_scene, opts, cond, VIEW, seeds=(1,))
    assert 10 < img.mean() < 245 and np.abs(img - day).mean() > 5


def test_schema_file_matches_the_options():
    text = (REPO / "workflow" / "schemas" / "synthetic.schema.yaml").read_text()
    assert text == schema_yaml(), "regenerate workflow/schemas/synthetic.schema.yaml (see its header)"
    schema = yaml.safe_load(text)
    assert schema == json_schema() and schema["additionalProperties"] is False
    assert all("default" in p for p in schema["properties"].values())
    import jsonschema

    jsonschema.validate({"preset": "default", "seed": 0}, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"preset": "default", "sede": 0}, schema)
    defaults = {k: p["default"] for k, p in schema["properties"].items()}
    assert resolve(defaults) == resolve({})


def test_script_runs_like_snakemake(tmp_path):
    out = tmp_path / "demo"
    snakemake = SimpleNamespace(input=[], params=SimpleNamespace(options={**SMALL, "workers": None}), output=[str(out)],
                                log=[str(tmp_path / "generate.log")], threads=1)
    runpy.run_path(str(REPO / "workflow" / "scripts" / "generate_synthetic.py"), init_globals={"snakemake": snakemake})
    assert (out / "3D-models" / "aachen_v_1_1" / "images.bin").is_file()
    assert "images in" in (tmp_path / "generate.log").read_text()


def test_aachen_adapter_reads_it(tiny):
    from adaptloc.datasets import load_dataset

    root, meta = tiny
    ds = load_dataset("demo", "synthetic", root, ["night"])
    assert len(ds.references) == 16 and len(ds.queries["night"]) == 12 and ds.has_ground_truth("night")
    v = ds.view("query/night/synthphone/night_0001.jpg")
    ref = _views(meta)[v.name][1]
    np.testing.assert_allclose(v.pose.matrix(), ref.matrix(), atol=1e-8)
