"""Running the real Snakefile from tests, in a temporary working directory."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

PROJECT = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")
# The tiny synthetic configuration of the end-to-end and SLURM tests (a user can run it too).
TINY_CONFIG = PROJECT / ".test" / "config.yaml"


def tiny_config() -> dict:
    """.test/config.yaml as a dict. Tests write it out again with write_config; its key order
    does not matter (the rules pass dict params in one canonical form, adaptloc.config.canonical)."""
    return yaml.safe_load(TINY_CONFIG.read_text())


def write_config(path: Path, config: dict) -> Path:
    path.write_text(yaml.safe_dump(config))
    return path


# Snakemake's core budget for the tests' runs: twice the reference machine's 2 cores. Every
# job computes with its rule's own threads, so outputs do not depend on --cores
# (tests/test_reproducibility.py runs at 1 on one CPU); a tiny job spends most of its few seconds starting Python and
# importing torch, which two jobs a core overlap (the tiny online streams: 227 s instead of
# 354 s at --cores 2, the same outputs by benchmarks/same_outputs.py).
CORES = 4


def snakemake(workdir: Path, config: Path, *args: str, dry_run: bool = True, timeout: int = 900, cores: int = CORES,
              env: dict | None = None, cpus: set[int] | None = None) -> subprocess.CompletedProcess:
    """`snakemake` on the project's Snakefile with only `config` (the project's
    config.yaml is replaced, not merged), with `env` added to the environment and, given
    `cpus`, on those CPUs only (as a machine with fewer cores)."""
    cmd = [str(SNAKEMAKE), "--snakefile", str(PROJECT / "Snakefile"), "--directory", str(workdir),
           "--configfile", str(config), "--replace-workflow-config", "--cores", str(cores), *args]
    if dry_run:
        cmd.append("-n")
    env = dict(os.environ, OMP_NUM_THREADS="2", **(env or {}))
    preexec = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, preexec_fn=preexec)
