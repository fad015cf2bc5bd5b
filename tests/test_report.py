"""`arm3dof report`: committed numbers still reproduced, determinism, the checker itself."""

import json
import shutil
from pathlib import Path

import pytest

from arm3dof.commands import report
from arm3dof.reports import build

REPORTS = Path(__file__).resolve().parents[1] / "reports"
needs_reports = pytest.mark.skipif(not (REPORTS / "thesis" / "results.json").exists(), reason="reports/ not generated")


@needs_reports
def test_committed_thesis_report_is_reproduced(capsys):
    rc = report.main(["--only", "thesis", "--check", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "0 difference(s)" in out


@needs_reports
def test_two_regenerations_are_byte_identical(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    build.build(a, ["thesis"], committed=REPORTS, quiet=True)
    build.build(b, ["thesis"], committed=REPORTS, quiet=True)
    for p in sorted((a / "thesis").glob("*")):
        if p.suffix in (".md", ".json"):
            assert p.read_bytes() == (b / "thesis" / p.name).read_bytes(), p.name


@needs_reports
def test_checker_catches_a_changed_number(tmp_path):
    shutil.copytree(REPORTS / "thesis", tmp_path / "thesis")
    path = tmp_path / "thesis" / "results.json"
    doc = json.loads(path.read_text())
    doc["mpc_parameters"]["alpha"] *= 1.001
    path.write_text(json.dumps(doc))
    diffs = build.compare_trees(REPORTS, tmp_path, ["thesis"])
    assert any("mpc_parameters.alpha" in d for d in diffs)
    md = tmp_path / "thesis" / "README.md"
    md.write_text(md.read_text().replace("22.3378", "22.3379", 1))
    diffs = build.compare_trees(REPORTS, tmp_path, ["thesis"])
    assert any("22.3379" in d for d in diffs)


def test_bad_section_exits_2(capsys):
    assert report.main(["--only", "everything"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and len(err.strip().splitlines()) == 1


def test_bad_n_plants_exits_2(capsys):
    assert report.main(["--n-plants", "0", "--check"]) == 2
    assert "--n-plants" in capsys.readouterr().err


@needs_reports
def test_partial_run_keeps_the_other_sections_timings(tmp_path):
    # `report --only X` records X's timing and keeps the others' from the last run that made them
    out = tmp_path / "reports"
    shutil.copytree(REPORTS, out, ignore=shutil.ignore_patterns("*.png", "*.zip", "*.pkl", "*.csv"))
    (out / "provenance.json").write_text(json.dumps({"timing": {"tune-pid": 1.5, "nonsense": 2.0}}))
    build.write_reports(out, ["index"], quiet=True)
    timing = json.loads((out / "provenance.json").read_text())["timing"]
    assert timing["tune-pid"] == 1.5 and "index" in timing and "nonsense" not in timing
