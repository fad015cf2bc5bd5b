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


# --------------------------------------------------------------------------- the tournament section


@pytest.fixture(scope="module")
def tournament(tmp_path_factory):
    """The tournament section on 3 held-out plants (every reference, both injection points)."""
    out = tmp_path_factory.mktemp("tournament")
    build.build(out, ["tournament"], committed=REPORTS, n_plants=3, quiet=True)
    return out


@needs_reports
def test_tournament_section_has_every_row_with_intervals(tournament):
    from arm3dof.reports.tournament import HELD_OUT_SEED, SPECS

    folder = tournament / "tournament"
    for name in ("README.md", "results.json", "pass_rate_vs_iae.png", "sensitivity.png"):
        assert (folder / name).is_file(), name
    doc = json.loads((folder / "results.json").read_text())
    assert HELD_OUT_SEED not in (1, 7, 2022)  # tuning, robust-tuning and robustness seeds
    assert doc["config"]["plants"]["thesis step"] == 3 and len(doc["config"]["plants"]) == 7
    text = (folder / "README.md").read_text()
    expected = {"MPC 7.5 (thesis)", "PIDGA (Table 5.1)", "cmpc (defaults)", "nominal PID (tune-pid)"}
    expected |= {"robust MPC (tune-mpc --plants)", "robust cmpc (tune-mpc --controller cmpc --plants)"}
    expected |= {"robust PID (tune-pid --plants)", "RL nominal (PPO)", "RL randomized (PPO)", "RL randomized (SAC)"}
    assert expected <= set(doc["rows"])
    for label, row in doc["rows"].items():
        assert f"| {label} |" in text
        if row["missing"]:
            assert row["members"] == {} and row["missing"] in text
            continue
        for m in row["members"].values():
            for at in ("torque", "chi"):
                for s in SPECS:
                    r = m["all_references"][at][s]
                    assert r["rate"] == r["passed"] / r["n"] and r["ci"][0] <= r["rate"] <= r["ci"][1]
                    # passing on every reference is passing on each: never more plants than any one reference
                    assert all(r["passed"] <= ref[at][s]["passed"] for ref in m["per_reference"].values())
                v2 = m["all_references"][at]["v2"]["passed"]
                assert v2 <= min(m["all_references"][at][s]["passed"] for s in ("tracking", "rejection"))
                assert len(m["sensitivity"][at]["recovery"]) == len(doc["config"]["recovery_grid"])
    assert "Not reached" in text or "Reached" in text


@needs_reports
def test_tournament_section_is_reproduced_and_checked(tournament, tmp_path):
    again = tmp_path / "again"
    build.build(again, ["tournament"], committed=REPORTS, n_plants=3, quiet=True)
    assert build.compare_trees(again, tournament, ["tournament"]) == []
    tampered = tmp_path / "tampered"  # a copy: the module's fixture stays as built for the other tests
    shutil.copytree(tournament, tampered)
    path = tampered / "tournament" / "results.json"
    doc = json.loads(path.read_text())
    cell = doc["rows"]["cmpc (defaults)"]["members"][""]["all_references"]["chi"]["v2"]
    cell["passed"] += 1
    path.write_text(json.dumps(doc))
    diffs = build.compare_trees(again, tampered, ["tournament"])
    assert any("cmpc (defaults)" in d and "passed" in d for d in diffs)


def _committed_with(tournament: Path, tmp_path: Path) -> Path:
    """A copy of reports/ (no figures or pickles) whose tournament section is the 3-plant one."""
    committed = tmp_path / "committed"
    shutil.copytree(REPORTS, committed, ignore=shutil.ignore_patterns("*.png", "*.zip", "*.pkl", "*.csv"))
    shutil.rmtree(committed / "tournament")
    shutil.copytree(tournament / "tournament", committed / "tournament")
    return committed


@needs_reports
def test_tournament_spot_check_reruns_a_few_plants_and_rebuilds_the_text(tournament, tmp_path):
    committed = _committed_with(tournament, tmp_path)
    again, diffs = tmp_path / "again", []
    build.build(again, ["tournament"], committed=committed, n_plants=3, quiet=True, spot=2, diffs=diffs)
    assert diffs == [] and build.compare_trees(again, committed, ["tournament"]) == []


@needs_reports
def test_tournament_spot_check_finds_an_outcome_its_plants_contradict(tournament):
    import numpy as np

    from arm3dof.reports import tournament as T
    from arm3dof.reports.tournament_designs import rows
    from arm3dof.robust import draw_plants
    from arm3dof.robust.references import reference_set

    table = {r.label: r for r in rows({"committed": REPORTS})}
    designs = {
        "cmpc (defaults) []": table["cmpc (defaults)"].members[""],
        "MPC 7.5 (thesis) []": table["MPC 7.5 (thesis)"].members[""],
    }
    refs = reference_set(T.REFERENCE_SEED)
    names, counts = [r.name for r in refs], [3] * len(refs)
    committed = T.read_outcomes(tournament / "tournament" / T.OUTCOMES, list(designs), names, counts, every=False)
    sample = draw_plants(3, T.HELD_OUT_SEED)
    spot = T.spot_plants(3, 2)
    diffs, plants = T.spot_check(committed, designs, sample, refs, 2)
    assert diffs == [] and plants == list(spot)
    run = committed["cmpc (defaults) []"].runs[(names[0], "chi")]
    run["iae"] = run["iae"].copy()
    run["iae"][spot[1]] += 1e-12  # one re-run plant, by the last bit or so
    off = next(i for i in range(3) if i not in spot)
    run["v1"] = run["v1"].copy()
    run["v1"][off] = ~run["v1"][off]  # a plant the spot check does not re-run: the rebuilt tables show it
    diffs, _ = T.spot_check(committed, designs, sample, refs, 2)
    assert diffs == [
        f"tournament/{T.OUTCOMES}: cmpc (defaults) [] / {names[0]} / chi / iae: plants [{spot[1]}] re-run differ from the committed"
    ]
    assert np.sum(run["v1"]) != np.sum(
        T.read_outcomes(tournament / "tournament" / T.OUTCOMES, list(designs), names, counts, every=False)[
            "cmpc (defaults) []"
        ].runs[(names[0], "chi")]["v1"]
    )


@needs_reports
def test_tournament_spot_check_refuses_outcomes_of_another_configuration(tournament, tmp_path):
    from arm3dof.reports.tournament import OUTCOMES

    committed = _committed_with(tournament, tmp_path)
    with pytest.raises(ValueError, match=f"{OUTCOMES}: .* is missing or not 4 numbers"):
        build.build(tmp_path / "again", ["tournament"], committed=committed, n_plants=4, quiet=True, spot=2)
    (committed / "tournament" / OUTCOMES).write_bytes(b"not an npz")
    with pytest.raises(ValueError, match=f"{OUTCOMES}: cannot read"):
        build.build(tmp_path / "again2", ["tournament"], committed=committed, n_plants=3, quiet=True, spot=2)
