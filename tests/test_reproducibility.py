"""The same bits on every x86-64 machine (adaptloc.reproducibility): the CPU libraries'
vector-unit caps and fixed threads per stage.

The end-to-end test runs the tiny DAG as another machine would, beside the session's run
(tiny_run: this machine's own CPUs at --cores 4, the default `cpu_isa: avx2`): an AVX2-only CPU
(emulated here with the libraries' own caps, which is what such a CPU picks by itself, and
`cpu_isa: native`, so the pipeline adds nothing) with one core and Snakemake's --cores 3.
Every file must be the same bytes (benchmarks/same_outputs.py). Without the caps the same
comparison finds the dataset, the features, the models and the poses different on an
AVX-512 machine (docs/results.md); on a CPU without AVX-512 both runs are AVX2 and the test
checks the threads alone.
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from adaptloc import reproducibility

from .workflow import PROJECT, snakemake, tiny_config, write_config

TARGETS = ("results/tiny/pretrained/recall.csv", "results/tiny/ours/recall.csv")


def test_the_avx2_cap_names_each_librarys_own_control():
    controls = reproducibility.environment("avx2")
    assert controls["ATEN_CPU_CAPABILITY"] == "avx2" and controls["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert controls["MKL_CBWR"] == "AVX2" and controls["OPENBLAS_CORETYPE"] == "Haswell"
    assert "X86_V4" in controls["NPY_DISABLE_CPU_FEATURES"].split()
    assert reproducibility.environment("native") == {}
    with pytest.raises(ValueError, match="cpu_isa must be one of"):
        reproducibility.environment("avx512")


def test_a_process_under_the_cap_reports_avx2_and_one_thread(tmp_path):
    """What the libraries themselves say they use, in a process started with the
    environment `apply` gives (torch reads it when it loads)."""
    probe = ("import adaptloc.reproducibility as r; r.apply('avx2'); import subprocess, sys; "
             "print(subprocess.run([sys.executable, '-c', 'import torch; print(torch.backends.cpu.get_cpu_capability(), "
             "torch.get_num_threads())'], capture_output=True, text=True).stdout)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    capability, threads = out.stdout.split()
    assert capability in ("AVX2", "DEFAULT") and threads == "1", out.stdout  # DEFAULT: a CPU without AVX2


def test_a_library_loaded_before_the_cap_is_named():
    """torch and numpy loaded first, the cap set afterwards: on an AVX-512 CPU both still
    compute with AVX-512 kernels, and the check names them; under the cap, nothing."""
    late = ("import torch, numpy, os, adaptloc.reproducibility as r; os.environ['ADAPTLOC_CPU_ISA'] = 'avx2'; "
            "print(len(r.ignored_controls()), torch.backends.cpu.get_cpu_capability())")
    early = "import adaptloc.reproducibility as r; r.run_under('avx2'); import torch, numpy; print(len(r.ignored_controls()))"
    env = {k: v for k, v in os.environ.items() if k not in reproducibility.CONTROLS["avx2"] and k != "ADAPTLOC_CPU_ISA"}
    out = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env) for code in (late, early)]
    assert all(o.returncode == 0 for o in out), [o.stderr for o in out]
    named, capability = out[0].stdout.split()
    assert int(named) >= (capability == "AVX512"), out[0].stdout
    assert out[1].stdout.split() == ["0"], out[1].stdout


def test_the_caveat_says_when_numbers_may_differ(monkeypatch):
    monkeypatch.delenv("ADAPTLOC_CPU_ISA", raising=False)
    assert "not applied" in reproducibility.caveat()
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "native")
    assert "native" in reproducibility.caveat()
    monkeypatch.setenv("ADAPTLOC_CPU_ISA", "avx2")
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: {"sse4_2", "avx"})
    monkeypatch.setattr(reproducibility.platform, "machine", lambda: "x86_64")
    assert "no AVX2" in reproducibility.caveat()
    monkeypatch.setattr(reproducibility, "_cpu_flags", lambda: {"avx", "avx2", "fma"})
    assert reproducibility.caveat() is None
    monkeypatch.setattr(reproducibility.platform, "machine", lambda: "aarch64")
    assert "not x86-64" in reproducibility.caveat()


def test_changing_cpu_isa_reruns_nothing(tiny_run):
    work, _ = tiny_run
    cfg = write_config(work / "native.yaml", tiny_config() | {"cpu_isa": "native"})
    r = snakemake(work, cfg, "all")
    assert r.returncode == 0, r.stderr
    assert "Nothing to be done" in r.stdout + r.stderr, (r.stdout + r.stderr)[-3000:]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs os.sched_setaffinity to run on one core")
def test_an_avx2_machine_with_one_core_computes_the_same_bits(tiny_run, tmp_path):
    local, _ = tiny_run
    work = tmp_path / "avx2-one-core"
    cfg = write_config(tmp_path / "native.yaml", tiny_config() | {"cpu_isa": "native"})
    emulated = reproducibility.CONTROLS["avx2"]  # what an AVX2-only CPU's libraries pick by themselves
    r = snakemake(work, cfg, *TARGETS, dry_run=False, timeout=1200, cores=3, env=emulated,
                  cpus={min(os.sched_getaffinity(0))})
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for part in ("datasets", "results"):
        same = subprocess.run([sys.executable, PROJECT / "benchmarks" / "same_outputs.py", work / part, local / part],
                              capture_output=True, text=True, timeout=600)
        assert same.returncode == 0, same.stdout[-4000:] + same.stderr[-2000:]
