"""The pipeline's configuration outside Snakemake (tests, benchmarks, notebooks): config
files validated against the project's schema, with its defaults filled in, exactly as the
Snakefile sees them. The schema is the one home of every default."""
from __future__ import annotations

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
