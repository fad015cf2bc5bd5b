"""``arm3dof report --check`` covers every committed file under ``reports/``.

Each committed file is either compared by a section (its JSON and Markdown), regenerated with
its section (a figure in the section's folder), or listed in
:data:`arm3dof.reports.check.NOT_REGENERATED` with the reason no section can rebuild it. A new
file that fits none of them fails here, so the check cannot silently miss a report again (as it
missed ``robust-tuning/report.md``, which no section regenerated).
"""

from __future__ import annotations

import fnmatch
import subprocess
from pathlib import Path

from arm3dof.reports.build import SECTIONS
from arm3dof.reports.check import FIGURE_SUFFIXES, NOT_REGENERATED, compared_files, section_dir

REPO = Path(__file__).resolve().parents[1]
REPORTS = REPO / "reports"


def _committed() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "reports"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return [Path(p).relative_to("reports") for p in out.split()]


def _exempt(rel: Path) -> bool:
    return any(fnmatch.fnmatch(str(rel), pattern) for pattern in NOT_REGENERATED)


def test_every_committed_report_file_is_checked():
    compared = {rel for name in SECTIONS for rel in compared_files(REPORTS, name)}
    folders = {Path(section_dir(name)) for name in SECTIONS if name != "index"}
    missed = []
    for rel in _committed():
        if rel in compared or _exempt(rel):
            continue
        if rel.suffix in FIGURE_SUFFIXES and any(f in rel.parents for f in folders):
            continue
        missed.append(str(rel))
    assert missed == [], f"no section regenerates and compares: {missed}"


def test_the_exemptions_are_real_and_narrow():
    """Every exemption names committed files, and none of them is a file a section compares."""
    committed = _committed()
    compared = {rel for name in SECTIONS for rel in compared_files(REPORTS, name)}
    for pattern, reason in NOT_REGENERATED.items():
        hits = [rel for rel in committed if fnmatch.fnmatch(str(rel), pattern)]
        assert hits, f"NOT_REGENERATED[{pattern!r}] matches no committed file"
        assert reason
        assert not (set(hits) & compared), f"{pattern!r} exempts files that a section compares"


def test_the_stale_mappings_are_gone():
    # the shipped robust run's report and the policies' metrics are compared (issue 31, finding 3)
    assert Path("robust-tuning/report.md") in compared_files(REPORTS, "robust-tuning")
    assert Path("rl/ppo_torque/metrics.json") in compared_files(REPORTS, "rl")
    assert Path("robust-tuning-evaluation/README.md") in compared_files(REPORTS, "robust-tuning")


def test_the_tournament_is_compared():
    files = compared_files(REPORTS, "tournament")
    assert Path("tournament/README.md") in files and Path("tournament/results.json") in files


def test_a_committed_file_that_the_section_does_not_rebuild_is_a_difference(tmp_path):
    from arm3dof.reports.check import compare_trees

    new, old = tmp_path / "new", tmp_path / "old"
    for root in (new, old):
        (root / "thesis").mkdir(parents=True)
        (root / "thesis" / "results.json").write_text('{"a": 1.0}')
    (old / "thesis" / "stale.md").write_text("# left over\n")
    assert compare_trees(new, old, ["thesis"]) == [
        "thesis/stale.md: committed, but section thesis did not regenerate it"
    ]
    (new / "thesis" / "stale.md").write_text("# left over\n")
    assert compare_trees(new, old, ["thesis"]) == []
