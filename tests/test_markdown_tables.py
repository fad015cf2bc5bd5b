"""Every Markdown table the project commits or writes renders as a table on GitHub.

GitHub's table rule (GFM) splits a row at every unescaped ``|``, code spans included, so
a cell such as ``peak |tau|`` adds cells: a row with more cells than its header loses the
rest, and a header whose cell count differs from its delimiter row is no table at all
(raw text). A GFM parser (markdown-it-py) does not report either: it pads or drops cells.
So each table it finds is checked against its source lines, split as GFM splits them, and a
table-looking line (``| a | b |``) outside every parsed table and code block is reported too.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

from arm3dof._format import md_cell, md_table

REPO = Path(__file__).resolve().parents[1]
_PIPE = re.compile(r"(?<!\\)\|")


def _cells(line: str) -> int:
    """The number of cells GFM reads in one table row (leading and trailing pipes optional)."""
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|") and not s.endswith("\\|"):
        s = s[:-1]
    return len(_PIPE.split(s))


def table_problems(text: str, name: str) -> list[str]:
    """Rows whose cell count differs from their table's header, and table rows GFM does not see as a table."""
    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(text)
    lines = text.splitlines()
    problems: list[str] = []
    covered: set[int] = set()
    for tok in tokens:
        if tok.map is None:
            continue
        if tok.type in ("fence", "code_block", "html_block"):
            covered.update(range(*tok.map))
        if tok.type == "table_open":
            start, end = tok.map
            covered.update(range(start, end))
            head = _cells(lines[start])
            for i in range(start + 2, end):
                if lines[i].strip() and _cells(lines[i]) != head:
                    problems.append(f"{name}:{i + 1}: {_cells(lines[i])} cells, header {head}: {lines[i][:120]!r}")
    for i, line in enumerate(lines):
        if i not in covered and line.lstrip().startswith("|") and line.rstrip().endswith("|"):
            problems.append(f"{name}:{i + 1}: a table row outside any table GFM finds: {line[:120]!r}")
    return problems


def _committed_markdown() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "*.md"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return [REPO / p for p in out.split()]


def test_the_checker_finds_a_broken_table():
    broken = "| metric | value |\n|---|---|\n| peak |tau| | 3 |\n"
    assert "4 cells, header 2" in table_problems(broken, "x")[0]
    assert table_problems("| a | b |\n|---|\n", "x")  # header and delimiter disagree: raw text
    assert table_problems(md_table(["metric", "value"], [["peak |tau|", 3.0]]), "x") == []


def test_md_cell_escapes_pipes_once():
    assert md_cell("|tau|") == "\\|tau\\|"
    assert md_cell(md_cell("a|b")) == "a\\|b"
    with pytest.raises(ValueError, match="2 cells, the header 3"):
        md_table(["a", "b", "c"], [[1.0, 2.0]])


@pytest.mark.parametrize("path", _committed_markdown(), ids=lambda p: str(p.relative_to(REPO)))
def test_committed_markdown_tables_render(path):
    assert table_problems(path.read_text(encoding="utf-8"), str(path.relative_to(REPO))) == []


def test_a_fresh_tune_mpc_report_renders():
    from arm3dof.tuning.mpc import TuneConfig, report, tune

    text = report(tune(TuneConfig()))["report.md"].decode()
    assert "|" in text
    assert table_problems(text, "tune-mpc/report.md") == []


def test_a_fresh_tournament_report_renders(tmp_path):
    from arm3dof.reports import build

    build.build(tmp_path, ["tournament"], committed=REPO / "reports", n_plants=2, quiet=True)
    text = (tmp_path / "tournament" / "README.md").read_text()
    assert "peak \\|tau\\|" in text  # the one header cell with pipes, escaped
    assert table_problems(text, "tournament/README.md") == []
