"""Photometric models: how each condition lights the scene and how the sensor records it.

Radiance is computed per colour sample from the scene (albedo, normal, world position,
lamp positions, emission masks of windows and lamps, sun shadows), in linear light
(sRGB^2.2, as the night calibration: docs/design.md, "Synthetic benchmark"), then resolved to pixels, exposed, blurred,
given shot and read noise and encoded as 8-bit sRGB:

- day: sun (direction per image) with shadow map, Lambertian + sky/bounce ambient, auto exposure.
- night: warm street lamps (fall-off 1/(1 + d²/r²)), lit windows, faint cool ambient, low
  fixed exposure s, Gaussian blur, Poisson shot noise + read noise (docs/design.md, "Synthetic benchmark").
- dusk: low warm sun, blue sky light, lamps and windows half on.
- rain: overcast, wet darker ground reflecting the sky (Fresnel), haze, streaks.
- snow: overcast, snow on upward-facing surfaces, haze, falling flakes.
- lowlight: a photon-limited night: a phone at a fixed exposure a few percent of day's,
  a few lamps whose pools reach 15-50 % of daylight, a warm cast, 1,000 electrons at full
  scale (shot noise dominates), read noise, 0.5-1.5 px of blur, JPEG at phone quality.
"""
from __future__ import annotations

import numpy as np
import cv2

from ...camera import Camera
from ...geometry import Pose
from . import render as rd
from .scene import KIND, Scene

CONDITIONS = ("day", "night", "dusk", "rain", "snow", "lowlight")
LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)


def sun_vector(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def sample_params(condition: str, opts: dict, rng: np.random.Generator, num_lamps: int) -> dict:
    """Per-image parameters of a condition (JSON-serialisable; recorded in scene.json)."""
    p: dict = {"condition": condition}
    if condition in ("day", "dusk"):
        lo, hi = ((opts["day_sun_elevation_min_deg"], opts["day_sun_elevation_max_deg"]) if condition == "day"
                  else (-1.0, opts["dusk_sun_elevation_max_deg"]))
        p["sun_elevation_deg"] = float(rng.uniform(lo, hi))
        p["sun_azimuth_deg"] = float(rng.uniform(0, 360))
    jitter = {"day": opts["day_exposure_jitter_ev"], "night": opts["night_exposure_jitter_ev"],
              "lowlight": opts["night_exposure_jitter_ev"]}.get(condition, 0.3)
    p["exposure_ev"] = float(rng.uniform(-jitter, jitter))
    if condition in ("night", "dusk"):
        p["lamps_on"] = (rng.random(num_lamps) < opts["night_lamps_on_fraction"]).tolist()
    if condition == "lowlight":
        p["lamps_on"] = (rng.random(num_lamps) < opts["lowlight_lamps_on_fraction"]).tolist()
        p["lamp_daylight"] = float(rng.uniform(opts["lowlight_lamp_daylight_min"], opts["lowlight_lamp_daylight_max"]))
        p["blur_sigma_px"] = float(rng.uniform(opts["lowlight_blur_min_px"], opts["lowlight_blur_max_px"]))
    return p


def daylight(opts: dict) -> float:
    """Irradiance of an upward-facing surface under the highest sun and the sky: the unit
    in which the photon-limited night's lamp pools are given."""
    return 1.0 + opts["day_ambient"]


def lamp_foot_factor(scene: Scene, opts: dict) -> float:
    """The lamps' irradiance at their foot (the ground right below, at the lamps' mean
    height) per unit strength: the fall-off 1 / (1 + h²/r²) of `_irradiance`."""
    h = float(np.mean(scene.lamps[:, 2]))
    return 1.0 / (1.0 + h**2 / opts["night_lamp_radius_m"] ** 2)


def _sky(condition: str, ray: np.ndarray, sun: np.ndarray | None) -> np.ndarray:
    """Sky radiance (M, 3) along unit world rays."""
    el = np.clip(ray[:, 2], 0, 1)[:, None]
    if condition == "day":
        col = (1 - el) * np.array([0.80, 0.86, 0.95]) + el * np.array([0.30, 0.50, 0.90])
        glow = np.clip(rd.rowdot(ray, sun), 0, 1)[:, None] ** 32 * 2.0
        return 1.3 * col + glow
    if condition == "dusk":
        col = (1 - el) ** 3 * np.array([1.0, 0.55, 0.30]) + (1 - (1 - el) ** 3) * np.array([0.15, 0.20, 0.45])
        return 0.5 * col
    if condition in ("night", "lowlight"):  # light-polluted city sky: orange near the horizon, dark above
        return (1 - el) ** 4 * np.array([0.05, 0.035, 0.025]) + np.array([0.004, 0.005, 0.010])
    if condition == "rain":
        return np.broadcast_to(np.array([0.70, 0.72, 0.75]) * (0.8 + 0.3 * el), ray.shape).copy()
    return np.broadcast_to(np.array([0.85, 0.86, 0.88]) * (0.85 + 0.2 * el), ray.shape).copy()  # snow


LIGHTMAP_M = 0.1  # lamp light is smooth on each surface: precompute it on a 10 cm grid per quad


def _irradiance(P: np.ndarray, n: np.ndarray, c: np.ndarray, lamps: np.ndarray, radius: float) -> np.ndarray:
    """Irradiance (P, L) of each lamp at points P (P, 3) with normals n and plane offsets
    c = n·P: Lambert × 1/(1 + d²/r²) × a downward beam (streets get more light than roofs)."""
    out = np.zeros((len(P), len(lamps)), np.float32)
    px, py, pz = (np.ascontiguousarray(P[:, i]) for i in range(3))
    nx, ny, nz = (np.ascontiguousarray(n[:, i]) for i in range(3))
    r2 = radius**2
    for i, L in enumerate(lamps):
        dz = L[2] - pz
        d2 = (L[0] - px) ** 2
        d2 += (L[1] - py) ** 2
        d2 += dz * dz
        dist = np.sqrt(d2)
        cos = np.maximum(nx * L[0] + ny * L[1] + nz * L[2] - c, 0) / dist
        beam = 0.3 + 0.7 * np.maximum(dz, 0) / dist
        out[:, i] = cos * beam / (1 + d2 / r2)
    return out


def prepare(scene: Scene, opts: dict, conditions) -> None:
    """Precompute what every image of these conditions shares (the lamps' lightmaps), so
    that forked render workers inherit it instead of each computing it."""
    if {"night", "dusk", "lowlight"} & set(conditions):
        lightmaps(scene, opts, [True] * len(scene.lamps))


MAX_CACHED_SUMS = 2  # lamp sets kept summed: night's and dusk's (every lamp on) are one set; the
# photon-limited night draws a set per image, which would otherwise keep a lightmap per image


def lightmaps(scene: Scene, opts: dict, lamps_on) -> list[np.ndarray]:
    """Per quad, the irradiance of the lamps that are on, on a LIGHTMAP_M grid over
    (u, v) ∈ [0, 1]² (nv × nu float32). Cached on the scene: per-lamp layers once, the
    last MAX_CACHED_SUMS sums per set."""
    cache = scene.cache.setdefault(("lamps", opts["night_lamp_radius_m"]), {})
    sums = cache.setdefault("sums", {})
    key = tuple(bool(b) for b in lamps_on)
    if key in sums:
        return sums[key]
    if "layers" not in cache:
        grids, pts, nrm = [], [], []
        for o, e1, e2, n in zip(scene.origin, scene.e1, scene.e2, scene.normal):
            nu = max(2, int(np.ceil(np.linalg.norm(e1) / LIGHTMAP_M)) + 1)
            nv = max(2, int(np.ceil(np.linalg.norm(e2) / LIGHTMAP_M)) + 1)
            uu, vv = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv))
            pts.append(o + uu.reshape(-1, 1) * e1 + vv.reshape(-1, 1) * e2)
            nrm.append(np.repeat(n[None], nu * nv, 0))
            grids.append((nv, nu))
        P, N = np.concatenate(pts), np.concatenate(nrm)
        layers = _irradiance(P, N, (N * P).sum(1), scene.lamps, opts["night_lamp_radius_m"]) * scene.lamp_gain.astype(np.float32)
        cache["layers"], cache["grids"] = layers.astype(np.float16), grids
    on = np.asarray(key, bool)
    total = cache["layers"][:, on].astype(np.float32).sum(1)
    maps, k = [], 0
    for nv, nu in cache["grids"]:
        maps.append(total[k:k + nv * nu].reshape(nv, nu))
        k += nv * nu
    if len(sums) >= MAX_CACHED_SUMS:
        sums.pop(next(iter(sums)))
    sums[key] = maps
    return maps


def _lamps(scene: Scene, s: rd.Samples, params: dict, opts: dict, strength: float) -> np.ndarray:
    """Lamp irradiance (M,) at every sample, bilinear from the lightmaps (0 for sky)."""
    maps = lightmaps(scene, opts, params["lamps_on"])
    E = np.zeros(len(s.quad), np.float32)
    for q, sl in s.quads():
        lm = maps[q]
        nv, nu = lm.shape
        n = sl.stop - sl.start
        cols = 1024
        rows = -(-n // cols)
        mx = np.zeros(rows * cols, np.float32)
        my = np.zeros(rows * cols, np.float32)
        mx[:n], my[:n] = s.u[sl] * np.float32(nu - 1), s.v[sl] * np.float32(nv - 1)
        E[sl] = cv2.remap(lm, mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).reshape(-1)[:n]
    return strength * E


def radiance(scene: Scene, s: rd.Samples, params: dict, opts: dict, shadow: rd.ShadowMap | None) -> np.ndarray:
    """Linear radiance (M, 3) float32 of every sample under the condition `params['condition']`."""
    cond = params["condition"]
    f32 = lambda v: np.asarray(v, np.float32)  # noqa: E731
    M = len(s.quad)
    sky, hit = slice(0, int(s.starts[1])), slice(int(s.starts[1]), M)  # samples are sorted: sky first
    out = np.zeros((M, 3), np.float32)
    sun = sun_vector(params["sun_elevation_deg"], params["sun_azimuth_deg"]) if "sun_elevation_deg" in params else None
    out[sky] = _sky(cond, s.ray[sky].astype(np.float64), sun)
    n = s.normal[hit]
    alb = s.albedo[hit]
    kind = s.per_sample(scene.kind)[hit]
    nz = n[:, 2:3]
    if cond in ("day", "dusk"):
        if cond == "day":
            sun_col, sun_e = f32([1.0, 0.96, 0.88]), 1.0
            sky_col, sky_e = f32([0.75, 0.85, 1.0]), opts["day_ambient"]
        else:
            # light through more atmosphere: redder and weaker near the horizon
            f = float(np.clip(params["sun_elevation_deg"] / 6.0, 0, 1))
            sun_col, sun_e = f32([1.0, 0.55 + 0.2 * f, 0.3 + 0.2 * f]), 0.5 * f
            sky_col, sky_e = f32([0.55, 0.6, 0.9]), 0.18
        cos = np.maximum(rd.rowdot(n, sun), 0)
        if shadow is not None and sun[2] > 0:
            cos *= shadow.lit(s.position[hit], n)
        E = (np.float32(sun_e) * cos)[:, None] * sun_col
        E += np.float32(sky_e) * sky_col * (np.float32(0.55) + np.float32(0.45) * nz)
        E += np.float32(0.1 * sky_e) * (np.float32(0.5) - np.float32(0.5) * nz)  # light bounced off the ground
        out[hit] = alb * E
        if cond == "dusk":
            scale = opts["dusk_lights"]
            _add_night_lights(out, scene, s, hit, alb, kind, params, opts, opts["night_lamp_strength"] * scale,
                              opts["night_window_strength"] * scale, scale, opts["night_lamp_color"])
    elif cond == "night":
        out[hit] = alb * f32(opts["night_ambient"] * np.asarray(opts["night_ambient_color"]))
        _add_night_lights(out, scene, s, hit, alb, kind, params, opts, opts["night_lamp_strength"],
                          opts["night_window_strength"], 1.0, opts["night_lamp_color"])
    elif cond == "lowlight":
        out[hit] = alb * f32(opts["lowlight_ambient"] * np.asarray(opts["night_ambient_color"]))
        # strength such that the ground at a lamp's foot gets `lamp_daylight` of daylight
        strength = params["lamp_daylight"] * daylight(opts) / lamp_foot_factor(scene, opts)
        _add_night_lights(out, scene, s, hit, alb, kind, params, opts, strength, opts["lowlight_window_strength"],
                          opts["lowlight_window_strength"], opts["lowlight_lamp_color"])
    elif cond in ("rain", "snow"):
        amb = f32([0.85, 0.88, 0.92]) * np.float32(0.75 if cond == "rain" else 0.9)
        if cond == "snow":  # snow settles on surfaces facing up, patchy
            X = s.position[hit]
            patch = 0.5 + 0.25 * np.sin(X[:, 0] * 1.7 + np.sin(X[:, 1] * 2.3)) + 0.25 * np.sin(X[:, 1] * 3.1 + X[:, 0] * 0.7)
            cover = opts["snow_cover"] * np.clip((nz[:, 0] - 0.6) / 0.3, 0, 1) * np.clip(0.4 + patch, 0, 1)
            alb = alb * (1 - cover[:, None]) + 0.85 * cover[:, None]
        else:  # wet: darker, and the ground mirrors the sky (Schlick's Fresnel)
            wet = opts["rain_wetness"] * np.where(kind[:, None] == KIND["ground"], 1.0, 0.4)
            alb = alb * (1 - 0.5 * wet)
        out[hit] = alb * amb * (0.6 + 0.4 * nz)
        if cond == "rain":
            ray = s.ray[hit]
            cos_v = np.clip(-(ray * n).sum(1), 0, 1)
            F = 0.04 + 0.96 * (1 - cos_v) ** 5
            refl = ray - 2 * (ray * n).sum(1, keepdims=True) * n
            ground = (kind == KIND["ground"]) | (kind == KIND["decal"])
            out[hit] += (wet[:, :1] * F[:, None] * ground[:, None]) * _sky("rain", refl, None)
        # haze: light scattered towards the camera grows with distance
        vis = opts["rain_visibility_m"] if cond == "rain" else opts["snow_visibility_m"]
        fog = (1 - np.exp(-s.distance[hit] / vis))[:, None]
        out[hit] = out[hit] * (1 - fog) + fog * _sky(cond, np.array([[1.0, 0, 0]]), None)
    else:
        raise ValueError(f"unknown condition {cond!r}; expected one of {CONDITIONS}")
    return out


def _add_night_lights(out, scene, s, hit, alb, kind, params, opts, lamp_strength: float, window_strength: float,
                      head_strength: float, lamp_color):
    """Lamp light (its lamps on: params['lamps_on']), lit windows and glowing lamp heads."""
    lamp_col = np.asarray(lamp_color, np.float32)
    E = _lamps(scene, s, params, opts, lamp_strength)[hit]
    out[hit] += alb * (E[:, None] * lamp_col)
    heads = kind == KIND["lamp_head"]
    em = s.emission[hit]
    # lit windows glow with the colours of their interiors, warm light; lamp heads with the lamp's
    win = em * ~heads * np.float32(window_strength * 4.0)
    out[hit] += win[:, None] * alb * np.array([1.0, 0.85, 0.6], np.float32)
    out[hit] += (em * heads * np.float32(4.0 * head_strength))[:, None] * lamp_col


# linear (16-bit) -> 8-bit sRGB in one table lookup
_SRGB_LUT = (np.linspace(0, 1, 65536) ** (1 / rd.SRGB_GAMMA) * 255 + 0.5).astype(np.uint8)


# OpenCV 5 names Bayer layouts by their top-left 2×2 block; 4.x by a shifted one
_BAYER_RGGB = getattr(cv2, "COLOR_BayerRGGB2RGB", cv2.COLOR_BayerBG2RGB)
BLACK_LEVEL = 64  # raw offset (electrons = DN) so that read noise may go below zero


def sensor(linear: np.ndarray, exposure: float, full_well: float, read_noise: float, blur_sigma: float,
           rng: np.random.Generator) -> np.ndarray:
    """A phone camera: expose, optical blur, an RGGB Bayer sensor with Poisson shot noise
    (full_well electrons = full scale, saturating there) and Gaussian read noise
    (electrons), bilinear demosaicing, 8-bit sRGB. (H, W, 3) float -> (H, W, 3) uint8."""
    x = (linear * np.float32(exposure)).astype(np.float32)
    if blur_sigma > 0:
        x = cv2.GaussianBlur(x, (0, 0), blur_sigma, borderType=cv2.BORDER_REFLECT)
    if full_well > 0:
        H, W = x.shape[:2]
        raw = np.empty((H, W), np.float32)  # each photosite sees one colour
        raw[0::2, 0::2] = x[0::2, 0::2, 0]
        raw[0::2, 1::2] = x[0::2, 1::2, 1]
        raw[1::2, 0::2] = x[1::2, 0::2, 1]
        raw[1::2, 1::2] = x[1::2, 1::2, 2]
        electrons = rng.poisson(np.clip(raw, 0, 1).astype(np.float64) * full_well).astype(np.float32)
        electrons += np.float32(read_noise) * rng.standard_normal((H, W), dtype=np.float32)
        dn = np.clip(np.rint(electrons + BLACK_LEVEL), 0, 65535).astype(np.uint16)
        rgb_dn = cv2.cvtColor(dn, _BAYER_RGGB)
        x = (rgb_dn.astype(np.float32) - np.float32(BLACK_LEVEL)) / np.float32(full_well)
    idx = (np.clip(x, 0, 1) * np.float32(65535) + np.float32(0.5)).astype(np.uint16)
    return _SRGB_LUT[idx]


def _overlay_weather(img: np.ndarray, cond: str, opts: dict, rng: np.random.Generator) -> np.ndarray:
    """Rain streaks or snow flakes between the camera and the scene (image-space particles)."""
    H, W = img.shape[:2]
    layer = np.zeros((H, W), np.float32)
    if cond == "rain":
        n = int(opts["rain_streaks"] * W * H / (640 * 480))
        slant = rng.uniform(-0.2, 0.2)
        for _ in range(n):
            x, y = rng.uniform(0, W), rng.uniform(0, H)
            L = rng.uniform(8, 30) * H / 480
            cv2.line(layer, (int(x), int(y)), (int(x + slant * L), int(y + L)), float(rng.uniform(0.2, 0.6)), 1, cv2.LINE_AA)
        layer = cv2.GaussianBlur(layer, (0, 0), 0.7)
        col = np.array([0.8, 0.82, 0.85], np.float32)
    elif cond == "snow":
        n = int(opts["snow_flakes"] * W * H / (640 * 480))
        for _ in range(n):
            r = rng.uniform(0.6, 3.0) * H / 480
            cv2.circle(layer, (int(rng.uniform(0, W)), int(rng.uniform(0, H))), max(1, int(round(r))),
                       float(rng.uniform(0.5, 1.0)), -1, cv2.LINE_AA)
        layer = cv2.GaussianBlur(layer, (0, 0), 1.0)
        col = np.array([0.95, 0.95, 0.97], np.float32)
    else:
        return img
    a = np.clip(layer, 0, 1)[..., None]
    return img * (1 - a) + a * col


SENSOR = {  # exposure key for auto exposure (None = fixed), full well, read noise, blur
    "day": ("day_full_well", "day_read_noise", None),
    "night": ("night_full_well", "night_read_noise", "night_blur_sigma_px"),
    "dusk": ("dusk_full_well", "night_read_noise", None),
    "rain": ("day_full_well", "day_read_noise", None),
    "snow": ("day_full_well", "day_read_noise", None),
    "lowlight": ("lowlight_full_well", "lowlight_read_noise", None),  # blur drawn per image
}
FIXED_EXPOSURE = {"night": "night_exposure", "lowlight": "lowlight_exposure"}  # the others expose automatically
AUTO_KEY = {"day": 0.18, "dusk": 0.10, "rain": 0.16, "snow": 0.22}


def photograph(scene: Scene, camera: Camera, pose: Pose, params: dict, opts: dict,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Render one image: returns (H, W, 3) uint8 sRGB and (H, W) float32 z-depth (0 = sky)."""
    cond = params["condition"]
    s, depth, _ = rd.cast(scene, camera, pose, antialias=opts["antialias"], max_aniso=opts["max_anisotropy"])
    shadow = None
    if cond in ("day", "dusk") and opts["shadow_map_size"] > 0:
        sun = sun_vector(params["sun_elevation_deg"], params["sun_azimuth_deg"])
        if sun[2] > 0.02:
            shadow = rd.shadow_map(scene, sun, int(opts["shadow_map_size"]))
    L = rd.resolve(s, radiance(scene, s, params, opts, shadow), camera.width, camera.height)
    L = _overlay_weather(L, cond, opts, rng)
    fw, rn, blur = SENSOR[cond]
    if cond in FIXED_EXPOSURE:
        exposure = opts[FIXED_EXPOSURE[cond]]
    else:  # auto exposure: scene key (log-average luminance) -> AUTO_KEY
        lum = rd.rowdot(L.reshape(-1, 3), LUMA)
        exposure = AUTO_KEY[cond] / float(np.exp(np.mean(np.log(lum + 1e-4))))
    exposure *= 2.0 ** params["exposure_ev"]
    params["exposure"] = float(exposure)
    blur_sigma = params.get("blur_sigma_px", float(opts[blur]) if blur else 0.0)
    img = sensor(L, exposure, float(opts[fw]), float(opts[rn]), blur_sigma, rng)
    return img, depth
