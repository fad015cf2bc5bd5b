"""Issue 33 class 5: numbers from files are checked like numbers from flags, errors name the file and the key.

``--gains`` (a tune-pid result), a policy's ``config.json`` and ``policy.npz``: each has
one schema; every case here was accepted, or failed later with a message naming neither
file nor key, before.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from arm3dof import limits
from arm3dof._io import read_json

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "reports" / "rl" / "ppo_torque"
GOOD = [1.0, 2.0, 3.0]


def _gains(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "result.json"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "kp",
    ['"1"', "true", "null", '["1", 2, 3]', "[1, true, 3]", "[1, null, 3]", "[1, 2]", "{}", "1" + "0" * 5000],
)
def test_gains_file_numbers_are_json_numbers(tmp_path, kp):
    from arm3dof.control.base import load_pid_gains

    path = _gains(tmp_path, f'{{"gains": {{"kp": {kp}, "ki": [1, 1, 1], "kd": [1, 1, 1]}}}}')
    with pytest.raises(ValueError, match=r"result\.json") as info:
        load_pid_gains(path)
    msg = str(info.value)
    assert "gains.kp" in msg or "not valid JSON" in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("constant", ["NaN", "Infinity", "-Infinity"])
def test_json_constants_are_not_numbers(tmp_path, constant):
    path = _gains(tmp_path, f'{{"gains": {{"kp": [{constant}, 1, 1], "ki": [1, 1, 1], "kd": [1, 1, 1]}}}}')
    with pytest.raises(ValueError, match=f"result.json.*{constant.lstrip('-')} is not a JSON number"):
        read_json(path)


def test_a_special_file_is_not_read(tmp_path):
    with pytest.raises(ValueError, match="'/dev/zero' is not a regular file"):
        read_json("/dev/zero")
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 101)
    with pytest.raises(ValueError, match="over 100 bytes"):
        read_json(big, max_bytes=100)


def test_the_design_friction_fraction_has_the_tuners_range(tmp_path):
    from arm3dof.control.base import load_pid_design

    doc = {"gains": {"kp": GOOD, "ki": GOOD, "kd": GOOD}, "design": {"friction_fraction": 0.5}}
    path = _gains(tmp_path, json.dumps(doc))
    assert load_pid_design(path)["friction_fraction"] == 0.5
    doc["design"]["friction_fraction"] = 1e5  # accepted before, then failed in ArmParams.viscous
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"result.json.*design.friction_fraction must be a number in \[0, 1\]"):
        load_pid_design(path)


def test_simulate_gains_error_is_one_line_naming_the_key(tmp_path, capsys):
    from arm3dof.commands import simulate

    path = _gains(tmp_path, '{"gains": {"kp": [1, "2", 3], "ki": [1, 1, 1], "kd": [1, 1, 1]}}')
    assert simulate.main(["--controller", "pid", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gains.kp" in err and "result.json" in err, err


def _policy_copy(tmp_path: Path, **env_kwargs) -> Path:
    out = tmp_path / "policy"
    shutil.copytree(POLICY, out)
    config = json.loads((out / "config.json").read_text())
    config["env_kwargs"].update(env_kwargs)
    (out / "config.json").write_text(json.dumps(config))
    return out


@pytest.mark.parametrize(
    "key, value",
    [
        ("control_period", True),
        ("control_period", "abc"),
        ("control_period", 1e308),
        ("torque_limit", -40.0),
        ("torque_limit", 1e308),
        ("chi_limit", 0),
        ("action", "velocity"),
        ("model", 3),
    ],
)
def test_policy_config_env_kwargs_schema(tmp_path, key, value):
    from arm3dof.agents.policy import load_policy, read_policy_config

    directory = _policy_copy(tmp_path, **{key: value})
    with pytest.raises(ValueError, match=f"config.json.*env_kwargs.{key}"):
        read_policy_config(directory)
    with pytest.raises(ValueError, match=f"env_kwargs.{key}"):
        load_policy(directory)


def test_policy_config_nan_names_file(tmp_path):
    from arm3dof.agents.policy import read_policy_config

    directory = _policy_copy(tmp_path)
    text = (directory / "config.json").read_text().replace('"control_period": 0.01', '"control_period": NaN')
    (directory / "config.json").write_text(text)
    with pytest.raises(ValueError, match=r"config\.json.*NaN is not a JSON number"):
        read_policy_config(directory)


def test_policy_npz_is_not_decompressed_beyond_its_limit(tmp_path, monkeypatch):
    """A small archive that declares a huge array is refused from its directory, before decompressing."""
    from arm3dof.agents import network

    path = tmp_path / "policy.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("params.npy", np.zeros(2**16).tobytes())  # 512 KiB of zeros, a few hundred bytes stored
    assert path.stat().st_size < 10_000
    monkeypatch.setattr(network, "MAX_POLICY_BYTES", 2**16)
    read = []
    real_read = zipfile.ZipExtFile.read
    monkeypatch.setattr(zipfile.ZipExtFile, "read", lambda self, *a: read.append(1) or real_read(self, *a))
    with pytest.raises(ValueError, match="decompressed; at most 65536"):
        network.PolicyNetwork.load(path)
    assert read == []  # nothing was decompressed


def test_the_shipped_policy_still_loads():
    from arm3dof.agents.policy import load_policy

    assert load_policy(POLICY).control_period == 0.01
    assert limits.MAX_POLICY_BYTES > (POLICY / "policy.npz").stat().st_size
