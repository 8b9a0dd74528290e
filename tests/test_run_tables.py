"""benchmarks/run_tables.py: a document's run tables are its reports' tables, and a run
whose report differs is told so, with the rows."""
import subprocess
import sys

from .workflow import PROJECT

SCRIPT = PROJECT / "benchmarks" / "run_tables.py"
TABLE = """Recall (%) at 0.25 m, 2° / 0.5 m, 5° / 5 m, 10°; n = test queries.

| method | day (n = 50) | night (n = 200) |
| --- | --- | --- |
| pretrained | 88.0 / 88.0 / 88.0 | 68.5 / 73.0 / 78.0 |
| ours | 88.0 / 88.0 / 88.0 | 69.5 / 76.0 / 81.5 |
"""


def run(*args):
    return subprocess.run([sys.executable, SCRIPT, *map(str, args)], capture_output=True, text=True, timeout=120)


def test_a_table_is_written_from_its_report_and_checked_against_another_run(tmp_path):
    report = tmp_path / "results" / "demo" / "report" / "recall.md"
    report.parent.mkdir(parents=True)
    report.write_text(TABLE + "\nNote: cpu_isa is native: numbers may differ.\n")
    doc = tmp_path / "README.md"
    doc.write_text(f"# Title\n\n<!-- run table: {report} (written by benchmarks/run_tables.py; do not edit) -->\n"
                   "an old typed table\n<!-- /run table -->\n\nAfter.\n")
    assert run("write", doc).returncode == 0
    text = doc.read_text()
    assert "an old typed table" not in text and "| ours | 88.0 / 88.0 / 88.0 | 69.5 / 76.0 / 81.5 |" in text
    assert "Written from `" in text and "cpu_isa" in text and "Note:" not in text and text.endswith("After.\n")
    assert run("check", doc).returncode == 0

    other = tmp_path / "elsewhere" / "demo" / "report" / "recall.md"
    other.parent.mkdir(parents=True)
    other.write_text(TABLE.replace("69.5 / 76.0", "70.0 / 76.0"))
    r = run("check", doc, "--report", other)
    assert r.returncode == 1 and "DIFFERS" in r.stdout
    assert "this run: | ours | 88.0 / 88.0 / 88.0 | 70.0 / 76.0 / 81.5 |" in r.stdout, r.stdout
    other.write_text(TABLE)
    assert run("check", doc, "--report", other).returncode == 0


def test_a_document_without_a_run_table_says_where_it_goes(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("no table\n")
    r = run("check", doc)
    assert r.returncode == 1 and "<!-- run table:" in r.stderr
