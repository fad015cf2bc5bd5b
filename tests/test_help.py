"""``--help`` of every command: plain text (no reStructuredText markup), help on every option, defaults shown."""

from __future__ import annotations

import pytest

from arm3dof import cli


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_help_is_plain_and_every_option_is_explained(name, capsys):
    assert cli.main([name, "--help"]) == 0
    text = capsys.readouterr().out
    description = text.split("\n\n")[1]
    assert "``" not in text and ":func:" not in text and ":mod:" not in text, description
    assert not description.lstrip().startswith(("`", ":", "*")), description
    import importlib

    module = importlib.import_module(cli.COMMANDS[name][0])
    parser = (getattr(module, "build_parser", None) or module._parser)()
    missing = [a.option_strings[0] for a in parser._actions if a.option_strings and not a.help]
    assert not missing, f"{name}: options without help text: {missing}"


def test_tune_mpc_model_shows_its_default(capsys):
    assert cli.main(["tune-mpc", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "plant and nominal model (default thesis)" in text
