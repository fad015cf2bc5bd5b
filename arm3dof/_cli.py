"""Pending alias of :mod:`arm3dof.commands._cli` (issue 12).

The shared command-line helpers live in ``arm3dof/commands/_cli.py``. This alias is kept only
for ``arm3dof/agents/train.py`` and ``arm3dof/agents/evaluate.py``, whose commands move to
``arm3dof/commands/`` next; remove it with them (``tests/test_architecture.py`` lists all
three as pending).
"""

from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    check_writable_dir,
    finite_float,
    integer,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
    three_floats,
)

__all__ = [
    "ArgumentParser",
    "CommandError",
    "check_writable_dir",
    "finite_float",
    "integer",
    "non_negative_float",
    "non_negative_int",
    "positive_float",
    "positive_int",
    "run_command",
    "three_floats",
]
