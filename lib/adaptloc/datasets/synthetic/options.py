"""Options of the synthetic benchmark: one table of names, types, ranges and defaults.

`None` defaults mean "from the preset". `json_schema()` turns the table into the JSON
schema kept in workflow/schemas/synthetic.schema.yaml (a test keeps the two equal).
"""
from __future__ import annotations

from . import textures as tx

PRESETS: dict[str, dict] = {
    "default": dict(width=640, height=480, num_reference=120, num_day_queries=50, num_night_queries=236,
                    texture_px_per_m=80.0, shadow_map_size=1024),
    "tiny": dict(width=320, height=240, num_reference=16, num_day_queries=4, num_night_queries=12,
                 texture_px_per_m=40.0, shadow_map_size=512),
}

# name: (type, default, minimum, maximum, description). Types: int, float, bool, str, color, photos.
SPEC: dict[str, tuple] = {
    "preset": ("str", "default", None, None, "size preset: default (120 db, 50 day, 236 night, 640x480) or tiny"),
    "seed": ("int", 0, 0, 2**32 - 1, "seeds every random choice; same seed -> byte-identical images"),
    "width": ("int", None, 32, 4096, "image width in pixels (null: preset)"),
    "height": ("int", None, 32, 4096, "image height in pixels (null: preset)"),
    "fov_deg": ("float", 65.0, 20.0, 120.0, "horizontal field of view of every camera"),
    "num_reference": ("int", None, 1, 100000, "reference (db) images (null: preset)"),
    "num_day_queries": ("int", None, 0, 100000, "day queries (null: preset)"),
    "num_night_queries": ("int", None, 0, 100000, "night queries (null: preset)"),
    "num_dusk_queries": ("int", 0, 0, 100000, "dusk queries"),
    "num_rain_queries": ("int", 0, 0, 100000, "rain queries"),
    "num_snow_queries": ("int", 0, 0, 100000, "snow queries"),
    "num_lowlight_queries": ("int", 0, 0, 100000, "photon-limited night queries"),
    "workers": ("int", None, 1, 256, "render processes (null: all available CPUs); output does not depend on it"),
    "jpeg_quality": ("int", 95, 1, 100, "cv2 JPEG quality of every image"),
    # rendering
    "texture_px_per_m": ("float", None, 8.0, 400.0, "texture resolution on façades (null: preset)"),
    "antialias": ("bool", True, None, None, "4 sub-samples on pixels at surface edges"),
    "max_anisotropy": ("int", 4, 1, 4, "texture taps along the footprint at grazing angles (1, 2 or 4)"),
    "shadow_map_size": ("int", None, 0, 8192, "sun shadow map resolution, 0 = no shadows (null: preset)"),
    # scene
    "material_photos": ("photos", list(tx.DEFAULT_MATERIAL_PHOTOS), None, None,
                        "skimage.data photos giving grain to walls and ground"),
    "poster_photos": ("photos", list(tx.DEFAULT_POSTER_PHOTOS), None, None,
                      "skimage.data photos for shop windows, posters, window interiors, decals"),
    "num_pillars": ("int", 6, 0, 100, "free-standing pillars in the square"),
    "num_kiosks": ("int", 2, 0, 10, "kiosks with posters in the square"),
    "num_cars": ("int", 6, 0, 40, "parked cars (boxes) along the walls"),
    "num_decals": ("int", 10, 0, 200, "ground decals (covers, plaques)"),
    "lamp_spacing_m": ("float", 12.0, 4.0, 100.0, "street lamp spacing along the walls"),
    # cameras
    "camera_height_m": ("float", 1.6, 0.2, 10.0, "mean eye height"),
    "camera_height_std_m": ("float", 0.05, 0.0, 1.0, "std of the eye height"),
    "pitch_mean_deg": ("float", 3.0, -30.0, 30.0, "mean upward tilt"),
    "pitch_std_deg": ("float", 4.0, 0.0, 30.0, "std of the tilt"),
    "roll_std_deg": ("float", 2.0, 0.0, 30.0, "std of the roll"),
    "min_wall_distance_m": ("float", 3.0, 0.5, 10.0, "cameras keep this far from the façades"),
    "max_median_depth_m": ("float", 40.0, 5.0, 500.0, "reject views whose median depth is larger"),
    "min_query_overlap": ("float", 0.3, 0.0, 1.0,
                          "share of a query's surface points some reference must see at a similar angle and scale"),
    # day
    "day_sun_elevation_min_deg": ("float", 15.0, 1.0, 90.0, "lowest sun by day"),
    "day_sun_elevation_max_deg": ("float", 60.0, 1.0, 90.0, "highest sun by day"),
    "day_ambient": ("float", 0.45, 0.0, 5.0, "sky light relative to the sun"),
    "day_exposure_jitter_ev": ("float", 0.5, 0.0, 4.0, "auto-exposure error, uniform in ±EV"),
    "day_full_well": ("float", 20000.0, 0.0, 60000.0, "electrons at full scale by day (0 = no sensor noise)"),
    "day_read_noise": ("float", 2.0, 0.0, 1000.0, "read noise (electrons) by day"),
    # night (docs/design.md, "Synthetic benchmark")
    "night_exposure": ("float", 0.03, 1e-4, 10.0, "exposure s multiplying linear radiance"),
    "night_exposure_jitter_ev": ("float", 0.25, 0.0, 4.0, "exposure variation between night images, ±EV"),
    "night_lamp_strength": ("float", 4.0, 0.0, 100.0, "street lamp irradiance at d = 0 (calibrated once: benchmarks/calibration.md)"),
    "night_lamp_radius_m": ("float", 5.0, 0.1, 100.0, "lamp fall-off radius r in 1 / (1 + d²/r²)"),
    "night_lamp_color": ("color", [1.0, 0.72, 0.42], None, None, "linear RGB of the sodium-like lamps"),
    "night_lamps_on_fraction": ("float", 1.0, 0.0, 1.0, "share of lamps lit in each night image"),
    "night_ambient": ("float", 0.04, 0.0, 10.0, "faint ambient (moon, sky glow)"),
    "night_ambient_color": ("color", [0.75, 0.85, 1.0], None, None, "linear RGB of the ambient light"),
    "night_lit_window_fraction": ("float", 0.35, 0.0, 1.0, "share of windows lit at night"),
    "night_window_strength": ("float", 1.0, 0.0, 100.0, "brightness of lit windows"),
    "night_blur_sigma_px": ("float", 1.0, 0.0, 10.0, "Gaussian blur of night images (pixels)"),
    "night_full_well": ("float", 2000.0, 1.0, 60000.0, "electrons at full scale at night (Poisson shot noise)"),
    "night_read_noise": ("float", 4.0, 0.0, 1000.0, "read noise (electrons) at night"),
    # optional conditions
    "dusk_sun_elevation_max_deg": ("float", 6.0, 0.0, 20.0, "highest sun at dusk (lowest -1°)"),
    "dusk_lights": ("float", 0.5, 0.0, 1.0, "lamps and windows at dusk relative to night"),
    "dusk_full_well": ("float", 6000.0, 0.0, 60000.0, "electrons at full scale at dusk"),
    "rain_wetness": ("float", 0.6, 0.0, 1.0, "darkening and sky reflection of wet surfaces"),
    "rain_visibility_m": ("float", 120.0, 1.0, 1e5, "haze: distance at which 63% of light is scattered"),
    "rain_streaks": ("int", 400, 0, 100000, "rain streaks per 640x480 image"),
    "snow_cover": ("float", 0.85, 0.0, 1.0, "snow cover on upward-facing surfaces"),
    "snow_visibility_m": ("float", 80.0, 1.0, 1e5, "haze distance in snow"),
    "snow_flakes": ("int", 600, 0, 100000, "snow flakes per 640x480 image"),
    # photon-limited night: a phone at very low light (docs/design.md, "Synthetic benchmark")
    "lowlight_exposure": ("float", 0.1, 1e-4, 10.0,
                          "fixed exposure: 6 % of the day's median auto exposure (1.7 on the demo's scene); calibrated once "
                          "(benchmarks/calibration.md)"),
    "lowlight_full_well": ("float", 1000.0, 1.0, 60000.0,
                           "electrons at full scale: a 1 um phone pixel's ~5,000 e- well at ~5x ISO gain"),
    "lowlight_read_noise": ("float", 2.0, 0.0, 1000.0, "read noise (electrons): phone CMOS sensors 1-3 e- at high gain"),
    "lowlight_lamp_daylight_min": ("float", 0.15, 0.0, 10.0,
                                   "lowest irradiance at a lamp's foot, as a share of daylight (drawn per image)"),
    "lowlight_lamp_daylight_max": ("float", 0.5, 0.0, 10.0, "highest irradiance at a lamp's foot, as a share of daylight"),
    "lowlight_lamps_on_fraction": ("float", 0.4, 0.0, 1.0, "share of lamps lit in each image: a few pools of light"),
    "lowlight_lamp_color": ("color", [1.0, 0.62, 0.32], None, None,
                            "linear RGB of warm lamps (~2,700 K) with no white balance: the warm cast"),
    "lowlight_ambient": ("float", 0.02, 0.0, 10.0, "faint ambient (sky glow), half the night's"),
    "lowlight_window_strength": ("float", 0.3, 0.0, 100.0,
                                 "brightness of lit windows and of the lamp heads' glow (night: 1.0 each)"),
    "lowlight_blur_min_px": ("float", 0.5, 0.0, 10.0,
                             "lowest Gaussian blur (pixels; drawn per image): optics and hand shake at long exposure"),
    "lowlight_blur_max_px": ("float", 1.5, 0.0, 10.0, "highest Gaussian blur (pixels)"),
    "lowlight_jpeg_quality": ("int", 85, 1, 100, "JPEG quality: the low end of phones' 85-95"),
}


def defaults() -> dict:
    return {k: (list(v[1]) if isinstance(v[1], list) else v[1]) for k, v in SPEC.items()}


def rendered_conditions(options: dict | None) -> list[str]:
    """The query conditions a dataset with these options renders (a count above 0, given
    or from its preset), in the generator's order."""
    from .conditions import CONDITIONS

    options = dict(options or {})
    preset = PRESETS.get(options.get("preset") or "default", {})
    count = lambda c: options.get(f"num_{c}_queries") if options.get(f"num_{c}_queries") is not None \
        else preset.get(f"num_{c}_queries", SPEC[f"num_{c}_queries"][1])  # noqa: E731
    return [c for c in CONDITIONS if count(c)]


def check_target_conditions(name: str, target_conditions: list[str], options: dict | None) -> None:
    """Before any job: every target condition of a synthetic dataset must be one it renders."""
    from .conditions import CONDITIONS

    rendered = rendered_conditions(options)
    unknown = [c for c in target_conditions if c not in CONDITIONS]
    if unknown:
        raise ValueError(f"datasets.{name}.target_conditions: the synthetic generator renders no condition {unknown}; "
                         f"it renders {', '.join(c for c in CONDITIONS if c != 'day')}")
    absent = [c for c in target_conditions if c not in rendered]
    if absent:
        counts = ", ".join(f"num_{c}_queries" for c in absent)
        raise ValueError(f"datasets.{name}.target_conditions: {absent} are not rendered (no queries); set {counts} "
                         f"above 0 in datasets.{name}.synthetic (rendered now: {', '.join(rendered)})")


def resolve(options: dict | None) -> dict:
    """Validate `options` (preset + overrides) and return the complete option dict.
    Raises ValueError naming the bad option; loads every photo once to check it is offline."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(SPEC))
    if unknown:
        raise ValueError(f"unknown synthetic-dataset options {unknown}; known: {sorted(SPEC)}")
    preset = options.get("preset") or "default"
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    out = defaults()
    out.update({k: v for k, v in options.items() if v is not None})
    for k, v in PRESETS[preset].items():
        if options.get(k) is None:
            out[k] = v
    out["preset"] = preset
    for name, (typ, _, lo, hi, _) in SPEC.items():
        v = out[name]
        if name == "workers" and v is None:
            continue
        if typ == "int":
            if isinstance(v, bool) or not isinstance(v, int) and not (isinstance(v, float) and v.is_integer()):
                raise ValueError(f"option {name} must be an integer, got {v!r}")
            out[name] = v = int(v)
        elif typ == "float":
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"option {name} must be a number, got {v!r}")
            out[name] = v = float(v)
        elif typ == "bool":
            if not isinstance(v, bool):
                raise ValueError(f"option {name} must be true or false, got {v!r}")
        elif typ == "color":
            if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(c, (int, float)) and c >= 0 for c in v)):
                raise ValueError(f"option {name} must be 3 non-negative numbers (linear RGB), got {v!r}")
            out[name] = [float(c) for c in v]
        elif typ == "photos":
            if not (isinstance(v, (list, tuple)) and v and all(isinstance(c, str) for c in v)):
                raise ValueError(f"option {name} must be a non-empty list of skimage.data names, got {v!r}")
            for photo in v:
                tx.load_photo(photo)  # raises ValueError if it is not available offline
            out[name] = list(v)
        if typ in ("int", "float") and ((lo is not None and v < lo) or (hi is not None and v > hi)):
            raise ValueError(f"option {name} = {v} is out of range [{lo}, {hi}]")
    for low, high in (("day_sun_elevation_min_deg", "day_sun_elevation_max_deg"),
                      ("lowlight_lamp_daylight_min", "lowlight_lamp_daylight_max"),
                      ("lowlight_blur_min_px", "lowlight_blur_max_px")):
        if out[low] > out[high]:
            raise ValueError(f"{low} must not exceed {high}")
    return out


def json_schema() -> dict:
    """JSON schema (draft 7) of the options dict, every property with its default."""
    props = {}
    for name, (typ, default, lo, hi, desc) in SPEC.items():
        if typ == "photos":
            p = {"type": "array", "items": {"type": "string"}, "minItems": 1}
        elif typ == "color":
            p = {"type": "array", "items": {"type": "number", "minimum": 0}, "minItems": 3, "maxItems": 3}
        elif name == "preset":
            p = {"type": "string", "enum": sorted(PRESETS)}
        else:
            p = {"type": {"int": "integer", "float": "number", "bool": "boolean", "str": "string"}[typ]}
            if lo is not None:
                p["minimum"] = lo
            if hi is not None:
                p["maximum"] = hi
        if default is None:
            p["type"] = [p["type"], "null"]
        p["default"] = default
        p["description"] = desc
        props[name] = p
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "synthetic dataset options (datasets.demo.synthetic)",
        "description": "Options of adaptloc.datasets.synthetic.generate; null values come from the preset: "
        + "; ".join(f"{k}: " + ", ".join(f"{a}={b}" for a, b in v.items()) for k, v in PRESETS.items()),
        "type": "object",
        "additionalProperties": False,
        "properties": props,
    }


def schema_yaml() -> str:
    """Text of workflow/schemas/synthetic.schema.yaml."""
    import yaml

    header = (
        "# JSON schema (in YAML) of the synthetic dataset options: config.yaml datasets.<name>.synthetic.\n"
        "# Generated from adaptloc.datasets.synthetic.options.SPEC; tests/test_synthetic.py keeps them equal.\n"
        "# Regenerate: python -c 'from adaptloc.datasets.synthetic.options import schema_yaml; "
        "print(schema_yaml(), end=\"\")' > workflow/schemas/synthetic.schema.yaml\n"
    )
    return header + yaml.safe_dump(json_schema(), sort_keys=False, width=110)
