"""How an output was made, recorded in the files its numbers come from and read back by
the reports.

Every HDF5 file the pipeline writes carries a `made_with` attribute and every checkpoint a
`made_with` entry: the job's CPU cap (cpu_isa), the CPU and the vector unit torch's
kernels use, the threads the stage computed with, the device its network ran on and the
project's commit. A report reads them from its inputs (`summarize`), so that it describes
the jobs that made the numbers, not the job that wrote the table (a login node under
SLURM, another checkout), and says when a results folder mixes files made otherwise.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from collections import Counter
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]
KEYS = ("cpu_isa", "cpu", "vector_unit", "device", "commit")  # what a report states; threads vary by stage

_RUN: dict = {}  # this process: the threads its stage fixed, the device its network ran on


def note_threads(threads: int) -> None:
    _RUN["threads"] = int(threads)


def note_device(device) -> None:
    """The device a network of this process runs on (backbones.base.resolve_device)."""
    name = str(device)
    if name.startswith("cuda"):
        import torch

        index = torch.device(device).index or 0
        name = f"{name} ({torch.cuda.get_device_name(index)})"
    _RUN["device"] = name


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit() -> str:
    """The project's commit (short hash, '+ local changes' when tracked files differ), or
    'unknown' outside a git checkout. Computed once per process."""
    if "commit" not in _RUN:
        try:
            head = subprocess.run(["git", "-C", str(PROJECT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                  text=True, check=True, timeout=30).stdout.strip()
            dirty = subprocess.run(["git", "-C", str(PROJECT), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=30).stdout.strip()
            _RUN["commit"] = head + (" + local changes" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            _RUN["commit"] = "unknown"
    return _RUN["commit"]


def made_with() -> dict:
    """How this process computes (the `made_with` of the files it writes)."""
    from .reproducibility import caveat

    torch = sys.modules.get("torch")
    return dict(
        cpu_isa=os.environ.get("ADAPTLOC_CPU_ISA", "not applied"),
        cpu=cpu_model(),
        vector_unit=torch.backends.cpu.get_cpu_capability() if torch is not None else "not loaded",
        threads=_RUN["threads"] if "threads" in _RUN else _environment_threads(),
        device=_RUN.get("device", "cpu"),
        commit=commit(),
        caveat=caveat() or "",
    )


def _environment_threads() -> int | None:
    """OMP_NUM_THREADS where it is one plain count (OpenMP also takes a list per level)."""
    value = os.environ.get("OMP_NUM_THREADS", "")
    return int(value) if value.isdigit() and int(value) > 0 else None


def read(path: Path | str) -> dict | None:
    """The `made_with` of one output (HDF5 attribute or checkpoint entry), None if it has none."""
    path = Path(path)
    if path.suffix == ".h5":
        import h5py

        with h5py.File(path, "r") as f:
            value = f.attrs.get("made_with")
        return json.loads(value) if value is not None else None
    if path.suffix == ".pt":
        from .io.checkpoints import load_checkpoint

        return load_checkpoint(path).get("made_with")
    raise ValueError(f"{path}: only HDF5 files and checkpoints record how they were made")


def describe(made: dict) -> str:
    return (f"cpu_isa {made['cpu_isa']}, {made['cpu']} ({made['vector_unit']} kernels), device {made['device']}, "
            f"commit {made['commit']}")


def summarize(paths: list[Path | str]) -> tuple[str, list[str]]:
    """The line "Made with: ..." of a report whose numbers come from `paths`, and the notes
    it needs: why its numbers may differ from another machine's (each job's own caveat, a
    GPU) and, when the files were not all made alike, which were made otherwise."""
    found = {str(p): read(p) for p in paths}
    unknown = sorted(p for p, m in found.items() if m is None)
    made = {p: m for p, m in found.items() if m is not None}
    notes = sorted({m["caveat"] for m in made.values() if m.get("caveat")})
    if any(m["device"].startswith("cuda") for m in made.values()):
        notes.append("networks ran on a GPU (device), whose numbers are not any CPU's")
    if unknown:
        notes.append(f"{len(unknown)} of {len(found)} inputs record nothing of how they were made (written by an older "
                     f"version: {', '.join(unknown[:3])}{' ...' if len(unknown) > 3 else ''})")
    kinds = Counter(describe(m) for m in made.values())
    if not kinds:
        return "Made with: unknown (no input records it).", notes
    common, count = kinds.most_common(1)[0]
    line = f"Made with: {common}" + (f" ({count} of {len(made)} inputs)" if len(kinds) > 1 else "") + "."
    if len(kinds) > 1:
        others = sorted((p, describe(m)) for p, m in made.items() if describe(m) != common)
        notes.append("this results folder mixes files made otherwise: " + "; ".join(f"{p}: {d}" for p, d in others[:5])
                     + (" ..." if len(others) > 5 else ""))
    return line, notes
