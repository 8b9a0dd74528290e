# JSON schema (in YAML) of the synthetic dataset options: config.yaml datasets.<name>.synthetic.
# Generated from adaptloc.datasets.synthetic.options.SPEC; tests/test_synthetic.py keeps them equal.
# Regenerate: python -c 'from adaptloc.datasets.synthetic.options import schema_yaml; print(schema_yaml(), end="")' > workflow/schemas/synthetic.schema.yaml
$schema: http://json-schema.org/draft-07/schema#
title: synthetic dataset options (datasets.demo.synthetic)
description: 'Options of adaptloc.datasets.synthetic.generate; null values come from the preset: default: width=640,
  height=480, num_reference=120, num_day_queries=50, num_night_queries=236, texture_px_per_m=80.0, shadow_map_size=1024;
  tiny: width=320, height=240, num_reference=16, num_day_queries=4, num_night_queries=12, texture_px_per_m=40.0,
  shadow_map_size=512'
type: object
additionalProperties: false
properties:
  preset:
    type: string
    enum:
    - default
    - tiny
    default: default
    description: 'size preset: default (120 db, 50 day, 236 night, 640x480) or tiny'
  seed:
    type: integer
    minimum: 0
    maximum: 4294967295
    default: 0
    description: seeds every random choice; same seed -> byte-identical images
  width:
    type:
    - integer
    - 'null'
    minimum: 32
    maximum: 4096
    default: null
    description: 'image width in pixels (null: preset)'
  height:
    type:
    - integer
    - 'null'
    minimum: 32
    maximum: 4096
    default: null
    description: 'image height in pixels (null: preset)'
  fov_deg:
    type: number
    minimum: 20.0
    maximum: 120.0
    default: 65.0
    description: horizontal field of view of every camera
  num_reference:
    type:
    - integer
    - 'null'
    minimum: 1
    maximum: 100000
    default: null
    description: 'reference (db) images (null: preset)'
  num_day_queries:
    type:
    - integer
    - 'null'
    minimum: 0
    maximum: 100000
    default: null
    description: 'day queries (null: preset)'
  num_night_queries:
    type:
    - integer
    - 'null'
    minimum: 0
    maximum: 100000
    default: null
    description: 'night queries (null: preset)'
  num_dusk_queries:
    type: integer
    minimum: 0
    maximum: 100000
    default: 0
    description: dusk queries
  num_rain_queries:
    type: integer
    minimum: 0
    maximum: 100000
    default: 0
    description: rain queries
  num_snow_queries:
    type: integer
    minimum: 0
    maximum: 100000
    default: 0
    description: snow queries
  num_lowlight_queries:
    type: integer
    minimum: 0
    maximum: 100000
    default: 0
    description: photon-limited night queries
  workers:
    type:
    - integer
    - 'null'
    minimum: 1
    maximum: 256
    default: null
    description: 'render processes (null: all available CPUs); output does not depend on it'
  jpeg_quality:
    type: integer
    minimum: 1
    maximum: 100
    default: 95
    description: cv2 JPEG quality of every image
  texture_px_per_m:
    type:
    - number
    - 'null'
    minimum: 8.0
    maximum: 400.0
    default: null
    description: "texture resolution on fa\xE7ades (null: preset)"
  antialias:
    type: boolean
    default: true
    description: 4 sub-samples on pixels at surface edges
  max_anisotropy:
    type: integer
    minimum: 1
    maximum: 4
    default: 4
    description: texture taps along the footprint at grazing angles (1, 2 or 4)
  shadow_map_size:
    type:
    - integer
    - 'null'
    minimum: 0
    maximum: 8192
    default: null
    description: 'sun shadow map resolution, 0 = no shadows (null: preset)'
  material_photos:
    type: array
    items:
      type: string
    minItems: 1
    default:
    - brick
    - gravel
    - grass
    description: skimage.data photos giving grain to walls and ground
  poster_photos:
    type: array
    items:
      type: string
    minItems: 1
    default:
    - coffee
    - chelsea
    - astronaut
    - rocket
    - cat
    - page
    - text
    - camera
    - coins
    - clock
    - immunohistochemistry
    - hubble_deep_field
    - stereo_motorcycle
    description: skimage.data photos for shop windows, posters, window interiors, decals
  num_pillars:
    type: integer
    minimum: 0
    maximum: 100
    default: 6
    description: free-standing pillars in the square
  num_kiosks:
    type: integer
    minimum: 0
    maximum: 10
    default: 2
    description: kiosks with posters in the square
  num_cars:
    type: integer
    minimum: 0
    maximum: 40
    default: 6
    description: parked cars (boxes) along the walls
  num_decals:
    type: integer
    minimum: 0
    maximum: 200
    default: 10
    description: ground decals (covers, plaques)
  lamp_spacing_m:
    type: number
    minimum: 4.0
    maximum: 100.0
    default: 12.0
    description: street lamp spacing along the walls
  camera_height_m:
    type: number
    minimum: 0.2
    maximum: 10.0
    default: 1.6
    description: mean eye height
  camera_height_std_m:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.05
    description: std of the eye height
  pitch_mean_deg:
    type: number
    minimum: -30.0
    maximum: 30.0
    default: 3.0
    description: mean upward tilt
  pitch_std_deg:
    type: number
    minimum: 0.0
    maximum: 30.0
    default: 4.0
    description: std of the tilt
  roll_std_deg:
    type: number
    minimum: 0.0
    maximum: 30.0
    default: 2.0
    description: std of the roll
  min_wall_distance_m:
    type: number
    minimum: 0.5
    maximum: 10.0
    default: 3.0
    description: "cameras keep this far from the fa\xE7ades"
  max_median_depth_m:
    type: number
    minimum: 5.0
    maximum: 500.0
    default: 40.0
    description: reject views whose median depth is larger
  min_query_overlap:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.3
    description: share of a query's surface points some reference must see at a similar angle and scale
  day_sun_elevation_min_deg:
    type: number
    minimum: 1.0
    maximum: 90.0
    default: 15.0
    description: lowest sun by day
  day_sun_elevation_max_deg:
    type: number
    minimum: 1.0
    maximum: 90.0
    default: 60.0
    description: highest sun by day
  day_ambient:
    type: number
    minimum: 0.0
    maximum: 5.0
    default: 0.45
    description: sky light relative to the sun
  day_exposure_jitter_ev:
    type: number
    minimum: 0.0
    maximum: 4.0
    default: 0.5
    description: "auto-exposure error, uniform in \xB1EV"
  day_full_well:
    type: number
    minimum: 0.0
    maximum: 60000.0
    default: 20000.0
    description: electrons at full scale by day (0 = no sensor noise)
  day_read_noise:
    type: number
    minimum: 0.0
    maximum: 1000.0
    default: 2.0
    description: read noise (electrons) by day
  night_exposure:
    type: number
    minimum: 0.0001
    maximum: 10.0
    default: 0.03
    description: exposure s multiplying linear radiance
  night_exposure_jitter_ev:
    type: number
    minimum: 0.0
    maximum: 4.0
    default: 0.25
    description: "exposure variation between night images, \xB1EV"
  night_lamp_strength:
    type: number
    minimum: 0.0
    maximum: 100.0
    default: 4.0
    description: 'street lamp irradiance at d = 0 (calibrated once: benchmarks/calibration.md)'
  night_lamp_radius_m:
    type: number
    minimum: 0.1
    maximum: 100.0
    default: 5.0
    description: "lamp fall-off radius r in 1 / (1 + d\xB2/r\xB2)"
  night_lamp_color:
    type: array
    items:
      type: number
      minimum: 0
    minItems: 3
    maxItems: 3
    default:
    - 1.0
    - 0.72
    - 0.42
    description: linear RGB of the sodium-like lamps
  night_lamps_on_fraction:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 1.0
    description: share of lamps lit in each night image
  night_ambient:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 0.04
    description: faint ambient (moon, sky glow)
  night_ambient_color:
    type: array
    items:
      type: number
      minimum: 0
    minItems: 3
    maxItems: 3
    default:
    - 0.75
    - 0.85
    - 1.0
    description: linear RGB of the ambient light
  night_lit_window_fraction:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.35
    description: share of windows lit at night
  night_window_strength:
    type: number
    minimum: 0.0
    maximum: 100.0
    default: 1.0
    description: brightness of lit windows
  night_blur_sigma_px:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 1.0
    description: Gaussian blur of night images (pixels)
  night_full_well:
    type: number
    minimum: 1.0
    maximum: 60000.0
    default: 2000.0
    description: electrons at full scale at night (Poisson shot noise)
  night_read_noise:
    type: number
    minimum: 0.0
    maximum: 1000.0
    default: 4.0
    description: read noise (electrons) at night
  dusk_sun_elevation_max_deg:
    type: number
    minimum: 0.0
    maximum: 20.0
    default: 6.0
    description: "highest sun at dusk (lowest -1\xB0)"
  dusk_lights:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.5
    description: lamps and windows at dusk relative to night
  dusk_full_well:
    type: number
    minimum: 0.0
    maximum: 60000.0
    default: 6000.0
    description: electrons at full scale at dusk
  rain_wetness:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.6
    description: darkening and sky reflection of wet surfaces
  rain_visibility_m:
    type: number
    minimum: 1.0
    maximum: 100000.0
    default: 120.0
    description: 'haze: distance at which 63% of light is scattered'
  rain_streaks:
    type: integer
    minimum: 0
    maximum: 100000
    default: 400
    description: rain streaks per 640x480 image
  snow_cover:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.85
    description: snow cover on upward-facing surfaces
  snow_visibility_m:
    type: number
    minimum: 1.0
    maximum: 100000.0
    default: 80.0
    description: haze distance in snow
  snow_flakes:
    type: integer
    minimum: 0
    maximum: 100000
    default: 600
    description: snow flakes per 640x480 image
  lowlight_exposure:
    type: number
    minimum: 0.0001
    maximum: 10.0
    default: 0.1
    description: 'fixed exposure: 6 % of the day''s median auto exposure (1.7 on the demo''s scene); calibrated
      once (benchmarks/calibration.md)'
  lowlight_full_well:
    type: number
    minimum: 1.0
    maximum: 60000.0
    default: 1000.0
    description: 'electrons at full scale: a 1 um phone pixel''s ~5,000 e- well at ~5x ISO gain'
  lowlight_read_noise:
    type: number
    minimum: 0.0
    maximum: 1000.0
    default: 2.0
    description: 'read noise (electrons): phone CMOS sensors 1-3 e- at high gain'
  lowlight_lamp_daylight_min:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 0.15
    description: lowest irradiance at a lamp's foot, as a share of daylight (drawn per image)
  lowlight_lamp_daylight_max:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 0.5
    description: highest irradiance at a lamp's foot, as a share of daylight
  lowlight_lamps_on_fraction:
    type: number
    minimum: 0.0
    maximum: 1.0
    default: 0.4
    description: 'share of lamps lit in each image: a few pools of light'
  lowlight_lamp_color:
    type: array
    items:
      type: number
      minimum: 0
    minItems: 3
    maxItems: 3
    default:
    - 1.0
    - 0.62
    - 0.32
    description: 'linear RGB of warm lamps (~2,700 K) with no white balance: the warm cast'
  lowlight_ambient:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 0.02
    description: faint ambient (sky glow), half the night's
  lowlight_window_strength:
    type: number
    minimum: 0.0
    maximum: 100.0
    default: 0.3
    description: 'brightness of lit windows and of the lamp heads'' glow (night: 1.0 each)'
  lowlight_blur_min_px:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 0.5
    description: 'lowest Gaussian blur (pixels; drawn per image): optics and hand shake at long exposure'
  lowlight_blur_max_px:
    type: number
    minimum: 0.0
    maximum: 10.0
    default: 1.5
    description: highest Gaussian blur (pixels)
  lowlight_jpeg_quality:
    type: integer
    minimum: 1
    maximum: 100
    default: 85
    description: 'JPEG quality: the low end of phones'' 85-95'
