"""The pipeline's configuration outside Snakemake (tests, benchmarks, notebooks): config
files validated against the project's schema, with its defaults filled in, exactly as the
Snakefile sees them. The schema is the one home of every default. `canonical` is the one
form in which the rules hand dict params to Snakemake."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import yaml

PROJECT = Path(__file__).resolve().parents[2]
SCHEMA = PROJECT / "workflow" / "schemas" / "config.schema.yaml"
CONFIG = PROJECT / "config.yaml"


def load_config(*paths: Path | str) -> dict:
    """The merged config of `paths` (later files override earlier ones key by key, as
    `snakemake --configfile a b`; none: config.yaml), validated, with defaults."""
    from snakemake.utils import update_config, validate

    config: dict = {}
    for path in paths or (CONFIG,):
        update_config(config, yaml.safe_load(Path(path).read_text()) or {})
    validate(config, str(SCHEMA))
    return config


def canonical(value):
    """`value` with every mapping's keys in sorted order, recursively; lists and tuples keep
    their order (it means something). The rules pass every dict param through this:
    Snakemake compares params by their repr, so a dict in the config file's order would
    rerun its jobs when only that order changed."""
    if isinstance(value, Mapping):
        # Sorted by type name first: YAML keys may mix types (1, "a"), which do not compare.
        return {k: canonical(value[k]) for k in sorted(value, key=lambda k: (type(k).__name__, k))}
    if isinstance(value, (list, tuple)):
        return type(value)(canonical(v) for v in value)
    return value
