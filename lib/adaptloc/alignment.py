"""A mapped model in the world's frame and metres: the similarity that takes the mapped
reference cameras to their known positions, from a file (`name x y z`, e.g. a survey or a
robot's odometry) or from the photos' EXIF GPS, estimated robustly by pycolmap
(`align_reconstruction_to_locations`: RANSAC over the camera centres, so a few bad
positions do not move it). The residuals are logged and written beside the model; an
alignment most of whose positions disagree with it is refused.

Positions that cannot pin a similarity are refused before it is fitted, each naming the
fix: fewer than MIN_POSITIONS (three fit exactly, with nothing left to check them), values
that look like degrees of latitude and longitude, a spread too small for the residual gate
(every camera would pass it whatever the fit) and positions so close to a line that the
rotation about it is left to their noise."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from . import logger
from .datasets.base import DatasetError, first_names

MIN_POSITIONS = 4  # a similarity is fitted from 3; one more at least to check it
SAMPLE = 3  # positions in one RANSAC sample of the similarity
SPREAD_PER_GATE = 4.0  # the positions' spread (RMS about their centre) in residual gates (alignment_max_error)


def read_positions(path: Path) -> dict[str, np.ndarray]:
    """`name x y z` per line (metres, world frame; '#' comments; names as in reference/,
    which may hold spaces). A line that is not that, a name given twice and a value that is
    not a finite number are refused with the file, the line and the fix."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such positions file; give one line `name x y z` (metres) per reference photo")
    out, lines = {}, {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.split()
        where = f"{path}:{number}: {line.strip()!r}"
        if len(fields) < 4:
            raise DatasetError(f"{where} is not `name x y z`: give the photo's name (as under reference/) and its three "
                               "coordinates in metres")
        name = " ".join(fields[:-3])
        try:
            xyz = np.array([float(v) for v in fields[-3:]])
        except ValueError:
            raise DatasetError(f"{where} is not `name x y z` with numbers in metres") from None
        if not np.isfinite(xyz).all():
            raise DatasetError(f"{where}: the coordinates must be finite numbers in metres; leave the photo out instead")
        if name in out:
            raise DatasetError(f"{where}: {name!r} has a position already on line {lines[name]}; give each photo once")
        out[name], lines[name] = xyz, number
    return out


def check_positions(target: np.ndarray, max_error: float, source: str, hint: str = "") -> None:
    """Refuse positions that cannot pin a similarity within a residual gate of
    `max_error` metres (module docstring), naming the fix (`hint`: said after a count
    that is too small, e.g. how the names must be written)."""
    if len(target) < MIN_POSITIONS:
        raise DatasetError(f"{source}: positions for {len(target)} registered images; aligning the model needs at least "
                           f"{MIN_POSITIONS} (a similarity is fitted from {SAMPLE}, and the others check it), off a line"
                           + (f" ({hint})" if hint else ""))
    lo, hi = target.min(0), target.max(0)
    if (np.abs(target[:, :2]) <= 180).all() and (hi - lo)[:2].max() < 0.1:
        raise DatasetError(f"{source}: the positions span {(hi - lo)[:2].max():.2g} m across and lie within ±180: they look "
                           "like latitude and longitude in degrees; give metres in a local frame (e.g. east, north, up "
                           "about one photo), or `positions: exif` for the photos' GPS")
    centred = target - target.mean(0)
    rms = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(target))  # RMS spread along each principal axis
    if np.sqrt((rms**2).sum()) < SPREAD_PER_GATE * max_error:
        raise DatasetError(f"{source}: the positions spread {np.sqrt((rms**2).sum()):.3g} m about their centre (RMS), too "
                           f"little for the residual gate of {max_error:g} m (mapping.alignment_max_error): every camera "
                           f"would pass it whatever the fit. Give positions spread over at least {SPREAD_PER_GATE:g}× the "
                           "gate, or lower mapping.alignment_max_error to the positions' accuracy (phone GPS: a few "
                           "metres; a survey: centimetres)")
    if rms[1] < max_error:
        raise DatasetError(f"{source}: the positions lie within {rms[1]:.2f} m (RMS) of a line, less than the residual gate "
                           f"of {max_error:g} m, so the rotation about that line would be left to their noise; add "
                           "positions of photos away from the line, or lower mapping.alignment_max_error to the "
                           "positions' accuracy")


def check_place_frame(name: str, dataset: dict, own_model: bool) -> None:
    """Before any job: ground truth is scored in the frame the model is aligned to, so
    beside EXIF positions that frame must be given (`enu_origin`); an origin without EXIF
    positions, or positions and a model declared in metres together, say two things."""
    positions, origin = dataset.get("positions"), dataset.get("enu_origin")
    truth = Path(dataset["root"]) / "ground_truth"
    if positions == "exif" and origin is None and truth.is_dir() and any(truth.glob("*.txt")):
        raise DatasetError(f"datasets.{name}: {truth} would be scored against EXIF positions put about the first photo "
                           "with GPS, a frame no ground truth can be written in; give datasets."
                           f"{name}.enu_origin: [latitude, longitude, altitude], the origin of the east-north-up frame "
                           "the ground truth is in, or remove ground_truth/")
    if origin is not None and positions != "exif":
        raise DatasetError(f"datasets.{name}.enu_origin is the origin of the photos' GPS frame; it needs positions: exif")
    if positions and own_model and dataset.get("reference_model_in_metres"):
        raise DatasetError(f"datasets.{name}: reference_model_in_metres says reference_model/ is in the world's frame "
                           "already, and positions would align it again; give one of the two")


def exif_positions(image_root: Path, names: list[str], origin: list[float] | None = None) -> dict[str, np.ndarray]:
    """Local east-north-up metres of the photos with EXIF GPS (latitude, longitude and
    altitude where given, below sea level negative) about `origin` (latitude, longitude,
    altitude: the frame ground truth is given in), else about the first such photo
    (pycolmap's GPSTransform, WGS84)."""
    import pycolmap
    from PIL import ExifTags, Image

    geodetic = {}
    for name in names:
        with Image.open(Path(image_root) / name) as image:
            gps = image.getexif().get_ifd(ExifTags.IFD.GPSInfo)
        if 2 not in gps or 4 not in gps:  # GPSLatitude, GPSLongitude
            continue
        lat = _degrees(gps[2]) * (-1 if gps.get(1) == "S" else 1)
        lon = _degrees(gps[4]) * (-1 if gps.get(3) == "W" else 1)
        alt = float(gps.get(6, 0.0)) * (-1 if below_sea_level(gps.get(5)) else 1)
        geodetic[name] = (lat, lon, alt)
    if not geodetic:
        return {}
    transform = pycolmap.GPSTransform(pycolmap.GPSTransfromEllipsoid.WGS84)
    lat0, lon0, alt0 = origin if origin is not None else next(iter(geodetic.values()))
    enu = transform.ellipsoid_to_enu(np.array(list(geodetic.values()), np.float64), lat0, lon0, alt0)
    return dict(zip(geodetic, np.asarray(enu)))


def below_sea_level(ref) -> bool:
    """EXIF GPSAltitudeRef: 1 below sea level; Pillow gives it as bytes (b'\\x01') or an int."""
    if isinstance(ref, (bytes, bytearray)):
        return ref[:1] == b"\x01"
    return ref == 1


def _degrees(dms) -> float:
    d, m, s = (float(v) for v in dms)
    return d + m / 60 + s / 3600


def align_model(model: Path, positions: dict[str, np.ndarray], output: Path, report: Path, *, max_error: float,
                source: str) -> Path:
    """Write `model` transformed by the similarity to `positions` (by the model's image
    names) into `output`, and each position's residual to `report` (CSV). Needs at least
    3 registered images with positions, not all on a line; refused when fewer than half of
    them lie within `max_error` metres of the aligned cameras (the worst are named)."""
    import pandas as pd
    import pycolmap

    from .io.colmap import publish_model
    from .io.files import atomic_write

    rec = pycolmap.Reconstruction(str(model))
    registered = {rec.images[i].name: i for i in rec.reg_image_ids()}
    mine = dict(positions)
    common = sorted(n for n in mine if n in registered)
    unknown = sorted(n for n in mine if n not in registered)
    logger.info("alignment to %s: %d positions, %d of them of the %d registered images%s", source, len(mine), len(common),
                len(registered), f" (not registered or not a reference: {first_names(unknown)})" if unknown else "")
    target = np.array([mine[n] for n in common]).reshape(-1, 3)
    check_positions(target, max_error, source, hint=f"names as under reference/, e.g. {next(iter(registered), '?')!r}")
    ransac = pycolmap.RANSACOptions()
    ransac.max_error = max_error
    sim = pycolmap.align_reconstruction_to_locations(rec, common, target, SAMPLE, ransac)
    if sim is None:
        raise DatasetError(f"{source}: no similarity puts {SAMPLE} of the {len(common)} cameras within {max_error:g} m "
                           "of their positions; check the positions (metres, the images' names) or raise the alignment's "
                           "max_error")
    rec.transform(sim)
    centres = np.array([rec.images[registered[n]].projection_center() for n in common])
    residuals = np.linalg.norm(centres - target, axis=1)
    inliers = residuals <= max_error
    order = np.argsort(-residuals)
    worst = ", ".join(f"{common[i]} {residuals[i]:.2f} m" for i in order[:5])
    logger.info("aligned: scale %.4g, residuals median %.3f m, max %.3f m; %d of %d within %g m; worst: %s", sim.scale,
                float(np.median(residuals)), float(residuals.max()), int(inliers.sum()), len(common), max_error, worst)
    if inliers.sum() * 2 < len(common):
        raise DatasetError(f"{source}: only {int(inliers.sum())} of {len(common)} positions lie within {max_error:g} m of "
                           f"the aligned cameras (worst: {worst}); the positions or the mapping are wrong")
    if not inliers.all():
        logger.warning("%d positions further than %g m from the aligned cameras (left out of the fit): %s",
                       int((~inliers).sum()), max_error, ", ".join(common[i] for i in order if not inliers[i]))
    with atomic_write(report) as tmp:
        pd.DataFrame(dict(name=common, residual_m=residuals, inlier=inliers)).assign(scale=sim.scale, source=source).to_csv(
            tmp, index=False, float_format="%.6g")
    tmp_dir = Path(str(output) + ".tmp")  # a fixed name: what a killed run leaves is removed by the next
    shutil.rmtree(tmp_dir, ignore_errors=True)
    tmp_dir.mkdir(parents=True)
    try:
        publish_model(rec, tmp_dir, output)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return Path(output)
