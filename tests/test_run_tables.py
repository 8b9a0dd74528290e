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
    report.write_text(TABLE + "\nMade with: cpu_isa native, Some CPU (AVX512 kernels), device cpu, commit abc1234.\n"
                      "\nNote: cpu_isa is native: numbers may differ.\n")
    doc = tmp_path / "README.md"
    doc.write_text(f"# Title\n\n<!-- run table: {report} (written by benchmarks/run_tables.py; do not edit) -->\n"
                   "an old typed table\n<!-- /run table -->\n\nAfter.\n")
    assert run("write", doc).returncode == 0
    text = doc.read_text()
    assert "an old typed table" not in text and "| ours | 88.0 / 88.0 / 88.0 | 69.5 / 76.0 / 81.5 |" in text
    # the stamp says how the run was made, from the report (not from this checkout's config: cpu_isa avx2)
    assert "made with cpu_isa native, Some CPU (AVX512 kernels), device cpu, commit abc1234:" in text, text
    assert "Note:" not in text and "Made with:" not in text and text.endswith("After.\n")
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


def written_document(tmp_path):
    """A README whose one run table was written from a demo report of TABLE."""
    report = tmp_path / "results" / "demo" / "report" / "recall.md"
    report.parent.mkdir(parents=True)
    report.write_text(TABLE)
    doc = tmp_path / "README.md"
    doc.write_text(f"<!-- run table: {report} (written by benchmarks/run_tables.py; do not edit) -->\n<!-- /run table -->\n")
    assert run("write", doc).returncode == 0
    return doc


def test_check_says_when_there_is_nothing_to_compare(tmp_path):
    doc = written_document(tmp_path)
    missing = run("check", doc, "--report", tmp_path / "nowhere" / "demo" / "report" / "recall.md")
    assert missing.returncode == 2 and "no such report" in missing.stdout
    other = tmp_path / "elsewhere" / "dev" / "report" / "seeds.md"
    other.parent.mkdir(parents=True)
    other.write_text(TABLE)
    unmatched = run("check", doc, "--report", other)
    assert unmatched.returncode == 2 and "no table from a report of this name" in unmatched.stdout
    assert "demo/report/recall.md" in unmatched.stdout


def test_rows_in_another_order_are_the_same_table(tmp_path):
    doc = written_document(tmp_path)
    lines = TABLE.splitlines()
    other = tmp_path / "elsewhere" / "demo" / "report" / "recall.md"
    other.parent.mkdir(parents=True)
    other.write_text("\n".join(lines[:4] + [lines[5], lines[4]]) + "\n")
    r = run("check", doc, "--report", other)
    assert r.returncode == 0 and "another order" in r.stdout, r.stdout
