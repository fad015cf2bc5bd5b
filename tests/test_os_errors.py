"""Issue 33 class 2: a failed file-system call in any command is one line and exit 2, the old set intact.

Every errno the issue names (full disk, file-size limit, permission, read-only file
system), injected where the command writes: inside a report section (``reports/build.py``
writing its files, where ``report`` ended in a traceback, exit 1) and at the swap of
``simulate``'s set. No leftovers stay beside the destination.
"""

from __future__ import annotations

import errno
import json
import os

import pytest

from arm3dof import _io

ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EACCES, errno.EPERM, errno.EROFS)


@pytest.mark.parametrize("code", ERRNOS, ids=[errno.errorcode[c] for c in ERRNOS])
def test_report_section_write_failure_is_one_line(tmp_path, monkeypatch, capsys, code):
    from arm3dof.commands import report
    from arm3dof.reports import build

    out = tmp_path / "reports"
    (out / "tune-mpc").mkdir(parents=True)
    (out / "tune-mpc" / "result.json").write_text('{"old": true}')

    def failing(target, ctx):
        target.mkdir(parents=True, exist_ok=True)
        (target / "report.md").write_text("half")
        raise OSError(code, os.strerror(code), str(target / "result.json"))

    monkeypatch.setitem(build.RUNNERS, "tune-mpc", failing)
    assert report.main(["--out", str(out), "--only", "tune-mpc", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and os.strerror(code) in err and "result.json" in err, err
    assert json.loads((out / "tune-mpc" / "result.json").read_text()) == {"old": True}
    assert sorted(p.name for p in out.iterdir()) == ["tune-mpc"]
    assert sorted(p.name for p in (out / "tune-mpc").iterdir()) == ["result.json"]


@pytest.mark.parametrize("code", ERRNOS, ids=[errno.errorcode[c] for c in ERRNOS])
def test_simulate_swap_failure_is_one_line(tmp_path, monkeypatch, capsys, code):
    from arm3dof.commands import simulate

    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("old")

    def failing(a, b):
        raise OSError(code, os.strerror(code), str(b))

    monkeypatch.setattr(_io, "_exchange", failing)
    assert simulate.main(["--seconds", "0.05", "--out", str(out)]) == 2
    err = "".join(line for line in capsys.readouterr().err.splitlines(True) if "compiling the" not in line)
    assert err.count("\n") == 1 and os.strerror(code) in err, err
    assert (out / "metrics.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
