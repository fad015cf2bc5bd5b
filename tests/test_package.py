"""``import arm3dof`` is light: its public names load on first use.

The package root imports only ``arm3dof._jit`` (the numba cache folder, set before numba is
imported) and registers the Gymnasium environment; the names of ``__all__`` come from
:mod:`arm3dof.control`, :mod:`arm3dof.model` and :mod:`arm3dof.simulation` on first use, so
that ``arm3dof --help`` and the command-line errors the dispatcher reports load no numba.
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


@pytest.mark.parametrize("module", ["arm3dof", "arm3dof.cli"])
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
    import importlib

    from arm3dof.simulation import simulate

    assert arm3dof.simulate is simulate
    for name in arm3dof.__all__:
        if name != "__version__":  # each name is the object its module defines, and dir() lists it
            assert getattr(arm3dof, name) is getattr(importlib.import_module(arm3dof._LAZY[name]), name), name
        assert name in dir(arm3dof)
    from arm3dof import PIDController, RigidBodyModel  # noqa: F401  (the from-import form too)


def test_an_unknown_name_is_an_attribute_error_naming_it():
    with pytest.raises(AttributeError, match="'arm3dof' has no attribute 'simulat'"):
        arm3dof.simulat  # noqa: B018
    with pytest.raises(ImportError, match="simulat"):
        from arm3dof import simulat  # noqa: F401
