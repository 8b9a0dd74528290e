"""The README's demo table is what `make demo` printed: written from a run's own report,
never typed, and checked against any other run.

    python benchmarks/readme_table.py write [results/demo/report/recall.md]
    python benchmarks/readme_table.py check [results/demo/report/recall.md]

`write` puts the report's tables (recall, and the paired differences) between the README's
`demo-table` markers with a line saying when, at which commit and on which machine the run
was made (this machine, now: run it where the demo ran, right after it). `check` says
whether a run's report agrees with the README's table: exit 0 when every row is the same,
1 with the rows that differ (`make demo` runs it after printing the table).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
from pathlib import Path

from adaptloc.config import load_config

PROJECT = Path(__file__).resolve().parents[1]
README = PROJECT / "README.md"
REPORT = PROJECT / "results" / "demo" / "report" / "recall.md"
BEGIN = "<!-- demo-table: written by benchmarks/readme_table.py from results/demo/report/recall.md; do not edit -->"
END = "<!-- /demo-table -->"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(PROJECT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(PROJECT), "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
        return out.stdout.strip() + (" with local changes" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"


def report_tables(report: Path) -> list[str]:
    """The report's table rows and headings, without its trailing note (a machine's
    caveat is not part of the table)."""
    if not report.exists():
        sys.exit(f"{report}: no report; run `make demo` first (it writes results/demo/report/recall.md)")
    return [line for line in report.read_text().splitlines() if not line.startswith("Note:")]


def readme_block(text: str) -> tuple[int, int]:
    lines = text.splitlines()
    try:
        start, end = lines.index(BEGIN), lines.index(END)
    except ValueError:
        sys.exit(f"{README}: no `demo-table` markers; put\n{BEGIN}\n{END}\nwhere the table goes")
    return start, end


def readme_tables(text: str) -> list[str]:
    start, end = readme_block(text)
    return [line for line in text.splitlines()[start + 1:end] if not line.startswith("Measured by `make demo`")]


def write(report: Path) -> None:
    text = README.read_text()
    start, end = readme_block(text)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    isa = load_config()["cpu_isa"]
    stamp = (f"Measured by `make demo` on {datetime.date.today().isoformat()}, commit {commit()}, {cpu_model()}, "
             f"{cores} cores, cpu_isa {isa}:")
    lines = text.splitlines()
    block = [BEGIN, stamp, "", *_strip_blank_ends(report_tables(report)), END]
    README.write_text("\n".join(lines[:start] + block + lines[end + 1:]) + "\n")
    print(f"{README}: demo table written from {report}")


def check(report: Path) -> int:
    ours, theirs = _strip_blank_ends(report_tables(report)), _strip_blank_ends(readme_tables(README.read_text()))
    if ours == theirs:
        print(f"{report} agrees with the README's table, row for row.")
        return 0
    print(f"{report} DIFFERS from the README's table:")
    for line in theirs:
        if line not in ours:
            print(f"  README: {line}")
    for line in ours:
        if line not in theirs:
            print(f"  run:    {line}")
    return 1


def _strip_blank_ends(lines: list[str]) -> list[str]:
    while lines and not lines[0].strip():
        lines = lines[1:]
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=["write", "check"])
    ap.add_argument("report", type=Path, nargs="?", default=REPORT)
    args = ap.parse_args()
    if args.action == "write":
        write(args.report)
    else:
        sys.exit(check(args.report))


if __name__ == "__main__":
    main()
