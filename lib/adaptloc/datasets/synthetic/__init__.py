"""The embedded synthetic benchmark: a metric town square by day and night with exact
ground truth, written in the Aachen Day-Night v1.1 layout (see generate.py)."""
from .generate import generate, write_colmap_model
from .options import PRESETS, SPEC, check_target_conditions, json_schema, rendered_conditions, resolve

__all__ = ["generate", "write_colmap_model", "PRESETS", "SPEC", "check_target_conditions", "json_schema",
           "rendered_conditions", "resolve"]
