"""``import arm3dof`` is light: its public names load on first use (issue 16, the warm tune-pid).

The package root imports only ``arm3dof._jit`` (the numba cache folder, set before numba is
imported) and registers the Gymnasium environment; the names of ``__all__`` come from
:mod:`arm3dof.control`, :mod:`arm3dof.model` and :mod:`arm3dof.simulation` on first use. So
does ``tune-pid``'s module: it starts its report worker before numba is loaded
(tests/test_figure_process.py checks the order in the command itself).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import arm3dof

HEAVY = ("numba", "scipy", "matplotlib", "pygad", "torch", "control", "stable_baselines3")

_PROBE = """
import json, sys
import {module}
import gymnasium
print(json.dumps({{"loaded": [m for m in {heavy!r} if m in sys.modules],
                   "registered": "Arm3DOF-v0" in gymnasium.envs.registry}}))
"""


@pytest.mark.parametrize("module", ["arm3dof", "arm3dof.commands.tune_pid", "arm3dof.cli"])
def test_importing_the_package_or_a_command_loads_no_heavy_dependency(module):
    run = subprocess.run(
        [sys.executable, "-c", _PROBE.format(module=module, heavy=HEAVY)],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    doc = json.loads(run.stdout)
    assert doc == {"loaded": [], "registered": True}


def test_every_public_name_resolves_and_is_listed():
    from arm3dof.simulation import simulate

    assert arm3dof.simulate is simulate
    assert set(arm3dof.__all__) == set(arm3dof._LAZY) | {"__version__"}  # the literal list and the lazy table agree
    for name in arm3dof.__all__:
        assert getattr(arm3dof, name) is not None, name
        assert name in dir(arm3dof)
    from arm3dof import PIDController, RigidBodyModel  # noqa: F401  (the from-import form too)


def test_an_unknown_name_is_an_attribute_error_naming_it():
    with pytest.raises(AttributeError, match="'arm3dof' has no attribute 'simulat'"):
        arm3dof.simulat  # noqa: B018
    with pytest.raises(ImportError, match="simulat"):
        from arm3dof import simulat  # noqa: F401
