"""The same bits on every x86-64 machine: the CPU libraries' own reproducibility controls.

Each numerical library the pipeline runs picks, when it loads, code for the vector unit
of the CPU under it, and AVX-512 code rounds differently from AVX2 code: torch's own
kernels (ATen), its convolutions (oneDNN) and BLAS (MKL), numpy's loops, the OpenBLAS
under numpy and scikit-learn, OpenCV's loops. Measured on the demo, that moved recall by
3.5 points between two machines (docs/results.md, "The same table on every machine").
Every one of these libraries has a documented control that caps the instruction set it
dispatches to; `environment("avx2")` gives them, read once when each library loads, so
they must be in the environment before the process imports it: the Snakefile sets them for
every job it starts (`apply`), and a process of one's own calls `apply` first thing.

The cap is AVX2 (with FMA): what every x86-64 CPU of the last decade has, so that such a
machine computes what an AVX-512 machine computes under the cap. The other half of the
same bits is a fixed number of threads per stage (a reduction split over two threads
rounds differently from one): `fix_threads`.
"""
from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

from . import logger

# name -> environment variables (each library's documented control).
CONTROLS: dict[str, dict[str, str]] = {
    "avx2": {
        "ATEN_CPU_CAPABILITY": "avx2",         # torch's own kernels (reductions, softmax, ...)
        "ONEDNN_MAX_CPU_ISA": "AVX2",          # torch's convolutions (oneDNN)
        "MKL_CBWR": "AVX2",                    # torch's BLAS: MKL's conditional numerical reproducibility
        "OPENBLAS_CORETYPE": "Haswell",        # numpy's and scikit-learn's BLAS: Haswell = AVX2 + FMA kernels
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy's loops: the AVX-512 groups off
        "OPENCV_CPU_DISABLE": "AVX512-SKX,AVX512-CLX",               # OpenCV's dispatched AVX-512 loops
    },
    "native": {},
}
ISAS = tuple(CONTROLS)
# Threads of a job whose stage does not set its own (`fix_threads`): one, not the
# machine's core count, which every library would take by default.
DEFAULT_THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def environment(isa: str) -> dict[str, str]:
    """The environment variables that cap the libraries at `isa` ('native': none)."""
    if isa not in CONTROLS:
        raise ValueError(f"cpu_isa must be one of {ISAS}, got {isa!r}")
    controls = dict(CONTROLS[isa])
    if "OPENCV_CPU_DISABLE" in controls and not _cpu_flags() & {"avx512f"}:
        del controls["OPENCV_CPU_DISABLE"]  # OpenCV warns in every process about features the CPU lacks
    return controls


def apply(isa: str) -> dict[str, str]:
    """Put the controls of `isa` and one thread per library (`DEFAULT_THREADS`) in this
    process's environment, for the processes it starts and the libraries it has not
    loaded yet; returns them."""
    controls = environment(isa) | DEFAULT_THREADS
    os.environ.update(controls)
    os.environ["ADAPTLOC_CPU_ISA"] = isa
    return controls


def run_under(isa: str) -> None:
    """For a script of one's own (the benchmarks): restart this process under `isa`'s
    controls unless its environment has chosen already (ADAPTLOC_CPU_ISA set, e.g. by the
    Snakefile or a caller comparing ISAs). The libraries read the controls when they load,
    so the restart is what makes them count whatever was imported before."""
    if os.environ.get("ADAPTLOC_CPU_ISA"):
        return
    apply(isa)
    sys.stdout.flush()
    os.execv(sys.executable, [sys.executable, *sys.orig_argv[1:]])


def fix_threads(threads: int) -> None:
    """`threads` intra-op threads for torch, BLAS and OpenMP, whatever the machine's core
    count: a stage's numbers depend on its thread count, not on the machine's."""
    import torch
    from threadpoolctl import threadpool_limits

    os.environ.update({k: str(threads) for k in DEFAULT_THREADS})  # for the libraries loaded later
    torch.set_num_threads(threads)
    threadpool_limits(threads)  # those loaded already
    logger.info("%d intra-op thread%s (torch, BLAS, OpenMP)", threads, "" if threads == 1 else "s")
    for warning in ignored_controls():
        logger.warning("%s", warning)


def ignored_controls() -> list[str]:
    """Libraries loaded in this process that report another vector unit than the cap
    (where they report one: torch's kernels, OpenBLAS)."""
    if os.environ.get("ADAPTLOC_CPU_ISA") != "avx2":
        return []
    out = []
    torch = sys.modules.get("torch")
    if torch is not None and torch.backends.cpu.get_cpu_capability() not in ("AVX2", "DEFAULT"):
        out.append(f"torch computes with {torch.backends.cpu.get_cpu_capability()} despite ATEN_CPU_CAPABILITY=avx2 "
                   "(was torch imported before the cap was set?): numbers may differ from another machine's")
    from threadpoolctl import threadpool_info

    for lib in threadpool_info():
        if lib.get("internal_api") == "openblas" and lib.get("architecture") not in (None, "Haswell", "Prescott", "Nehalem", "Sandybridge"):
            out.append(f"OpenBLAS ({lib['filepath']}) uses {lib['architecture']} kernels despite OPENBLAS_CORETYPE=Haswell: "
                       "numbers may differ from another machine's")
    return out


def _cpu_flags() -> set[str]:
    """The CPU's feature flags (Linux); empty where /proc/cpuinfo is not readable."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def caveat() -> str | None:
    """Why this process's numbers may differ from another machine's, or None when they
    should not: the controls are off (`cpu_isa: native`), or the CPU cannot run the cap."""
    isa = os.environ.get("ADAPTLOC_CPU_ISA")
    if isa is None:
        return "the CPU controls were not applied (adaptloc.reproducibility.apply): numbers are this CPU's own"
    if isa == "native":
        return "cpu_isa is native: every library uses this CPU's own vector unit, so numbers may differ from another machine's"
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return f"this is a {machine} CPU, not x86-64: the AVX2 cap does not apply and numbers may differ from an x86-64 machine's"
    flags = _cpu_flags()
    if flags and not {"avx2", "fma"} <= flags:
        return ("this CPU has no AVX2/FMA: the libraries fall back to older code and numbers may differ from an AVX2 "
                "machine's (between AVX2 and AVX-512 code the demo's recall moved by up to 3.5 points)")
    return None


def log_state(threads: int | None = None) -> None:
    """One log line: the cap and threads this job computes with, and a warning when its
    numbers may differ from another machine's."""
    isa = os.environ.get("ADAPTLOC_CPU_ISA", "not applied")
    logger.info("CPU: vector unit %s (cpu_isa)%s", isa, f", {threads} threads" if threads else "")
    warning = caveat()
    if warning:
        logger.warning("%s", warning)
