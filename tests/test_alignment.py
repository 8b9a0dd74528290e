"""A mapped place aligned to the world (adaptloc.alignment): a model in its own frame and
scale, the positions its cameras have in another (a known similarity), pycolmap's robust
alignment, with bad positions, too few, on a line, and from EXIF GPS."""
import numpy as np
import pytest
from PIL import ExifTags, Image

from adaptloc.alignment import align_model, exif_positions, read_positions
from adaptloc.datasets.base import DatasetError, View
from adaptloc.geometry import Pose, qvec_to_rotmat
from adaptloc.io.colmap import read_model, write_views_model

from .fixtures import CAMERA


def mapped(tmp_path, n=12, seed=0):
    """Cameras on a 30 × 20 m patch in the model's own frame and units (scale 1/7, rotated,
    shifted), and where they are in the world."""
    rng = np.random.default_rng(seed)
    world = np.c_[rng.uniform(0, 30, n), rng.uniform(0, 20, n), rng.uniform(1.5, 2.0, n)]
    R_w = qvec_to_rotmat([np.cos(0.4), 0.1, 0.2, np.sin(0.4)] / np.linalg.norm([np.cos(0.4), 0.1, 0.2, np.sin(0.4)]))
    scale, shift = 1 / 7, np.array([3.0, -1.0, 0.5])
    own = scale * world @ R_w.T + shift  # model = s R world + t
    views = [View(f"p{i:02d}.jpg", CAMERA, Pose.from_center(np.eye(3), c)) for i, c in enumerate(own)]
    model = write_views_model(views, tmp_path / "mapped")
    return model, {v.name: w for v, w in zip(views, world)}


def centres(model) -> dict:
    rec = read_model(model)
    return {im.name: im.projection_center() for im in rec.images.values()}


def test_the_aligned_model_puts_every_camera_at_its_position(tmp_path):
    model, world = mapped(tmp_path)
    align_model(model, world, tmp_path / "aligned", tmp_path / "alignment.csv", max_error=0.5, source="positions.txt")
    got = centres(tmp_path / "aligned")
    assert max(np.linalg.norm(got[n] - w) for n, w in world.items()) < 1e-6
    report = (tmp_path / "alignment.csv").read_text()
    assert report.startswith("name,residual_m,inlier,scale,source") and "positions.txt" in report


def test_a_few_bad_positions_do_not_move_it_and_are_named(tmp_path, caplog):
    model, world = mapped(tmp_path)
    bad = dict(world, **{"p03.jpg": world["p03.jpg"] + [40.0, 0, 0], "p07.jpg": world["p07.jpg"] + [0, -25.0, 3.0]})
    with caplog.at_level("WARNING", logger="adaptloc"):
        align_model(model, bad, tmp_path / "aligned", tmp_path / "alignment.csv", max_error=0.5, source="positions.txt")
    got = centres(tmp_path / "aligned")
    assert max(np.linalg.norm(got[n] - world[n]) for n in world if n not in ("p03.jpg", "p07.jpg")) < 1e-6
    assert "p03.jpg" in caplog.text and "p07.jpg" in caplog.text


def test_mostly_wrong_positions_too_few_or_on_a_line_are_refused(tmp_path):
    model, world = mapped(tmp_path)
    rng = np.random.default_rng(1)
    noise = {n: w + rng.uniform(-50, 50, 3) for n, w in world.items()}
    with pytest.raises(DatasetError, match="positions.txt: (only|no similarity)"):
        align_model(model, noise, tmp_path / "a1", tmp_path / "a1.csv", max_error=0.5, source="positions.txt")
    with pytest.raises(DatasetError, match="positions for 2 registered images; aligning the model needs at least 4"):
        align_model(model, dict(list(world.items())[:2], **{"nope.jpg": np.zeros(3)}), tmp_path / "a2", tmp_path / "a2.csv",
                    max_error=0.5, source="positions.txt")
    line = {n: np.array([float(i), 2.0 * i, 0.0]) for i, n in enumerate(world)}
    with pytest.raises(DatasetError, match=r"lie within \S+ m .RMS. of a line"):
        align_model(model, line, tmp_path / "a3", tmp_path / "a3.csv", max_error=0.5, source="positions.txt")
    assert not (tmp_path / "a1").exists() and not (tmp_path / "a3").exists()


def test_three_positions_fit_exactly_and_are_refused(tmp_path):
    """Three positions always fit a similarity, with nothing left to check it."""
    model, world = mapped(tmp_path)
    with pytest.raises(DatasetError, match="positions for 3 registered images; .* at least 4 .*fitted from 3"):
        align_model(model, dict(list(world.items())[:3]), tmp_path / "a", tmp_path / "a.csv", max_error=0.5, source="p.txt")


def test_positions_that_cannot_pin_the_alignment_are_refused(tmp_path):
    model, world = mapped(tmp_path)
    names = list(world)
    # latitude and longitude read as metres: every camera "within 5 m" of any fit
    degrees = {n: np.array([50.7753 + 1e-5 * w[1], 6.0839 + 1e-5 * w[0], 0.0]) for n, w in world.items()}
    with pytest.raises(DatasetError, match="look like latitude and longitude in degrees"):
        align_model(model, degrees, tmp_path / "a1", tmp_path / "a1.csv", max_error=5.0, source="p.txt")
    # a 20 m courtyard measured with phone GPS (5 m): the gate passes every camera
    with pytest.raises(DatasetError, match=r"spread .* m about their centre .RMS., too little for the residual gate of 5 m"):
        align_model(model, world, tmp_path / "a2", tmp_path / "a2.csv", max_error=5.0, source="p.txt")
    # nearly on a line: 10 cm off it, against a gate of 0.5 m
    rng = np.random.default_rng(2)
    line = {n: np.array([3.0 * i, 1.5 * i, 0.0]) + rng.normal(0, 0.1, 3) for i, n in enumerate(names)}
    with pytest.raises(DatasetError, match=r"within 0\.\d+ m .RMS. of a line, less than the residual gate of 0.5 m"):
        align_model(model, line, tmp_path / "a3", tmp_path / "a3.csv", max_error=0.5, source="p.txt")


@pytest.mark.parametrize("bad, message", [
    ("c.jpg 1 2", r"positions.txt:3: 'c.jpg 1 2' is not `name x y z`: give the photo's name"),
    ("1 2 3", r"positions.txt:3: '1 2 3' is not `name x y z`: give the photo's name"),
    ("c.jpg 1 two 3", r"positions.txt:3: 'c.jpg 1 two 3' is not `name x y z` with numbers"),
    ("c.jpg 1 nan 3", r"positions.txt:3: 'c.jpg 1 nan 3': the coordinates must be finite"),
    ("sub/a b.jpg 4 5 6", r"positions.txt:3: .*'sub/a b.jpg' has a position already on line 2"),
])
def test_a_positions_file_names_its_bad_line(tmp_path, bad, message):
    path = tmp_path / "positions.txt"
    path.write_text(f"# name x y z\nsub/a b.jpg 1 2 3\n{bad}\n")
    with pytest.raises(DatasetError, match=message):
        read_positions(path)
    path.write_text("# name x y z\nsub/a b.jpg 1 2 3\n")
    assert read_positions(path)["sub/a b.jpg"].tolist() == [1.0, 2.0, 3.0]


def _rational(value: float):
    d = int(value)
    m = int((value - d) * 60)
    return (d, m, round(((value - d) * 60 - m) * 60, 6))


def test_gps_written_into_the_photos_exif_gives_their_local_metres(tmp_path):
    """Photos whose GPS tags the test writes from known local positions (about 48.85° N,
    2.35° E): the east-north-up metres come back within centimetres; a photo without GPS
    is left out."""
    import pycolmap

    east_north_up = {"a.jpg": (0.0, 0.0, 35.0), "b.jpg": (12.0, 5.0, 36.0), "c.jpg": (-4.0, 20.0, 34.0)}
    gps = pycolmap.GPSTransform(pycolmap.GPSTransfromEllipsoid.WGS84)
    lat0, lon0, alt0 = 48.8530, 2.3499, 35.0
    geodetic = gps.enu_to_ellipsoid(np.array([np.subtract(v, (0, 0, alt0)) for v in east_north_up.values()]), lat0, lon0, alt0)
    for (name, _), (lat, lon, alt) in zip(east_north_up.items(), np.asarray(geodetic)):
        exif = Image.Exif()
        exif[ExifTags.IFD.GPSInfo] = {1: "N", 2: _rational(lat), 3: "E", 4: _rational(lon), 5: 0, 6: float(alt)}
        Image.new("RGB", (32, 24)).save(tmp_path / name, exif=exif)
    Image.new("RGB", (32, 24)).save(tmp_path / "d.jpg")
    found = exif_positions(tmp_path, ["a.jpg", "b.jpg", "c.jpg", "d.jpg"])
    assert set(found) == {"a.jpg", "b.jpg", "c.jpg"}
    for name, enu in east_north_up.items():
        assert np.allclose(found[name], np.subtract(enu, east_north_up["a.jpg"]), atol=0.05), (name, found[name])


def test_an_altitude_below_sea_level_keeps_its_sign(tmp_path):
    """Pillow reads GPSAltitudeRef back as bytes (b'\\x01' below sea level), whatever was written."""
    from adaptloc.alignment import below_sea_level

    for name, (ref, alt) in {"a.jpg": (0, 10.0), "b.jpg": (1, 20.0)}.items():
        exif = Image.Exif()
        exif[ExifTags.IFD.GPSInfo] = {1: "N", 2: (31, 30, 0.0), 3: "E", 4: (35, 30, 0.0), 5: ref, 6: alt}
        Image.new("RGB", (32, 24)).save(tmp_path / name, exif=exif)
    found = exif_positions(tmp_path, ["a.jpg", "b.jpg"])
    assert found["b.jpg"][2] - found["a.jpg"][2] == pytest.approx(-30.0, abs=0.05)  # -20 m against +10 m
    assert below_sea_level(b"\x01") and below_sea_level(1) and not below_sea_level(b"\x00") and not below_sea_level(None)


def test_exif_positions_about_a_given_origin(tmp_path):
    """Ground truth beside EXIF positions is in a frame the user gives (datasets.*.enu_origin)."""
    exif = Image.Exif()
    exif[ExifTags.IFD.GPSInfo] = {1: "N", 2: (48, 51, 0.0), 3: "E", 4: (2, 21, 0.0), 5: 0, 6: 35.0}
    Image.new("RGB", (32, 24)).save(tmp_path / "a.jpg", exif=exif)
    assert np.allclose(exif_positions(tmp_path, ["a.jpg"])["a.jpg"], 0)
    about = exif_positions(tmp_path, ["a.jpg"], origin=[48.85, 2.35, 30.0])["a.jpg"]
    assert 0 < about[0] < 20 and 0 < about[1] < 20 and about[2] == pytest.approx(5.0, abs=0.05)
