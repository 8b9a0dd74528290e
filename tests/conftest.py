import numpy  # noqa: F401  (numpy before pycolmap everywhere: docs/design.md, "Dependencies")
import os
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT.parent / "shared" / "data"


def shared_data(name: str) -> Path:
    path = SHARED_DATA / name
    if not path.exists():
        pytest.skip(f"real sample {path} not present (it lives in ../shared/data beside the project)")
    return path


@pytest.fixture(autouse=True, scope="session")
def _few_threads():
    os.environ.setdefault("OMP_NUM_THREADS", "2")


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """The tiny synthetic DAG's `all` run once per session with profiles/local, as a user
    runs it on one machine: the end-to-end tests read it, and the SLURM test compares its
    batch jobs' outputs with it. Returns the working directory and its config."""
    from .workflow import PROJECT, snakemake, tiny_config, write_config

    work = tmp_path_factory.mktemp("e2e")
    cfg = write_config(work / "config.yaml", tiny_config())
    r = snakemake(work, cfg, "--profile", str(PROJECT / "profiles" / "local"), "all", dry_run=False, timeout=1500)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return work, cfg
