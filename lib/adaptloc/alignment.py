"""A mapped model in the world's frame and metres: the similarity that takes the mapped
reference cameras to their known positions, from a file (`name x y z`, e.g. a survey or a
robot's odometry) or from the photos' EXIF GPS, estimated robustly by pycolmap
(`align_reconstruction_to_locations`: RANSAC over the camera centres, so a few bad
positions do not move it). The residuals are logged and written beside the model; an
alignment most of whose positions disagree with it is refused."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from . import logger
from .datasets.base import DatasetError, first_names

MIN_POSITIONS = 3


def read_positions(path: Path) -> dict[str, np.ndarray]:
    """`name x y z` per line (metres, world frame; '#' comments; names as in reference/)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such positions file; give one line `name x y z` (metres) per reference photo")
    out = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        *name, x, y, z = line.split()
        try:
            out[" ".join(name)] = np.array([float(x), float(y), float(z)])
        except ValueError:
            raise DatasetError(f"{path}:{number}: {line!r} is not `name x y z` with numbers in metres") from None
    return out


def exif_positions(image_root: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Local east-north-up metres of the photos with EXIF GPS (latitude, longitude and
    altitude where given), about the first such photo (pycolmap's GPSTransform, WGS84)."""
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
        alt = float(gps.get(6, 0.0)) * (-1 if gps.get(5) == 1 else 1)
        geodetic[name] = (lat, lon, alt)
    if not geodetic:
        return {}
    transform = pycolmap.GPSTransform(pycolmap.GPSTransfromEllipsoid.WGS84)
    lat0, lon0, alt0 = next(iter(geodetic.values()))
    enu = transform.ellipsoid_to_enu(np.array(list(geodetic.values()), np.float64), lat0, lon0, alt0)
    return dict(zip(geodetic, np.asarray(enu)))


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
    if len(common) < MIN_POSITIONS:
        raise DatasetError(f"{source}: positions for {len(common)} registered images; aligning the model needs at least "
                           f"{MIN_POSITIONS}, not on a line (names as under reference/, e.g. {next(iter(registered), '?')!r})")
    target = np.array([mine[n] for n in common])
    spread = np.linalg.svd(target - target.mean(0), compute_uv=False)
    if spread[1] <= 1e-6 * max(spread[0], 1e-12):
        raise DatasetError(f"{source}: the {len(common)} positions of registered images lie on a line, which leaves the "
                           "rotation about it unknown; add positions of photos off that line")
    ransac = pycolmap.RANSACOptions()
    ransac.max_error = max_error
    sim = pycolmap.align_reconstruction_to_locations(rec, common, target, MIN_POSITIONS, ransac)
    if sim is None:
        raise DatasetError(f"{source}: no similarity puts {MIN_POSITIONS} of the {len(common)} cameras within {max_error:g} m "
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
