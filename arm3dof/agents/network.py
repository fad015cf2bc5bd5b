"""A trained policy network evaluated in compiled float64 code, the same bits on every CPU.

torch trains the agents; it does not evaluate them. Its CPU kernels pick their
vectorisation (and so their rounding) from the processor they run on, so a policy run
through ``model.predict`` gives different trajectories on an AVX2 and an AVX-512 machine,
and a chaotic closed loop turns a last-digit difference into another settling time. Here
the deterministic actor is instead:

1. **Exported** once from the SB3 model in memory (:func:`network_from_sb3`): the linear
   layers' weights and biases (float32 in torch, stored exactly as float64), the activation
   of each layer, and the ``VecNormalize`` observation statistics. Supported: the
   ``MlpPolicy`` actors of PPO/A2C (``mlp_extractor.policy_net`` then ``action_net``, the
   mean action), SAC (``latent_pi``, ``mu``, then ``tanh``, the mode of the squashed
   Gaussian) and TD3 (``mu``, ending in ``Tanh``), with Tanh or ReLU activations.
2. **Stored** as ``policy.npz`` (:meth:`PolicyNetwork.save`): plain numeric arrays, read
   back with ``allow_pickle=False`` and validated (:meth:`PolicyNetwork.load`), so a policy
   file cannot run code.
3. **Evaluated** by :func:`forward` in numba, in float64, with a fixed order of
   operations: ``y_j = (sum_i W_ji x_i, i ascending) + b_j``, no BLAS, no fused
   multiply-add (numba does not contract without ``fastmath``), and a ``tanh`` built from
   +, -, *, / only (:func:`tanh`: Cody-Waite reduction and a degree-13 Taylor polynomial
   for exp), so not even libm is involved. The same inputs give the same bits on every
   x86-64 CPU; ``tests/test_reproducibility.py`` checks it against a ``NUMBA_CPU_NAME=generic``
   build, and ``tests/test_agents.py`` against torch's own ``predict`` (1e-5).

Normalisation is SB3's ``VecNormalize.normalize_obs``: ``clip((obs - mean) /
sqrt(var + epsilon), -clip_obs, clip_obs)``; then the network; then the action clipped to
[-1, 1] as ``predict`` clips it to the ``Box(-1, 1)`` action space. Where SB3 rounds the
normalised observation to float32 before the network, we keep float64: actions agree with
torch to about 1e-6.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from arm3dof._io import atomic_write_bytes
from arm3dof.limits import MAX_POLICY_BYTES

__all__ = [
    "ACTIVATIONS",
    "FORMAT",
    "POLICY_FILE",
    "PolicyNetwork",
    "forward",
    "forward_columns",
    "network_from_sb3",
    "tanh",
]

POLICY_FILE = "policy.npz"
FORMAT = "arm3dof-policy-1"
#: activation name -> code in the layout table
ACTIVATIONS = {"identity": 0, "tanh": 1, "relu": 2}
_LAYOUT_COLS = 5  # n_in, n_out, activation, offset of W (row-major, (n_out, n_in)), offset of b
MAX_WIDTH = 4096  # neurons per layer accepted from a file
MAX_LAYERS = 16

# --------------------------------------------------------------------------- compiled kernels

_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: hi has trailing zero bits
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
# 2**k for k = -64..64, exact powers of two (built once, frozen into the kernels).
_POW2 = np.array([2.0**k for k in range(-64, 65)])
# 1/n! for the Taylor polynomial of exp on |r| <= ln2/2 (degree 13: truncation < 2e-19).
_INV_FACT = np.array([1.0 / math.factorial(n) for n in range(14)])


@njit(cache=True, inline="always")
def _exp_reduced(x):
    """exp(x) for |x| <= 45 from +, -, *, / only (about 1 ulp)."""
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = _INV_FACT[13]
    for n in range(12, -1, -1):
        p = p * r + _INV_FACT[n]
    return p * _POW2[int(k) + 64]


@njit(cache=True, inline="always")
def tanh(x):
    """tanh(x) without libm: ``1 - 2 / (exp(2|x|) + 1)`` with the sign of x (abs error < 3e-16)."""
    if x != x:
        return x
    a = abs(x)
    if a >= 19.5:  # 1 - tanh(a) < 2 exp(-39) < 2**-55: tanh rounds to 1
        t = 1.0
    else:
        t = 1.0 - 2.0 / (_exp_reduced(2.0 * a) + 1.0)
    return t if x >= 0.0 else -t


@njit(cache=True, inline="always")
def _activate(v, code):
    if code == 1:
        return tanh(v)
    if code == 2:
        return v if v > 0.0 else 0.0
    return v


@njit(cache=True)
def forward_columns(layout, params, A, B):
    """Evaluate the network on every column of ``A`` (inputs x samples); return the array holding the output.

    ``A`` and ``B`` (rows: at least the widest layer) are overwritten. Each neuron's sum
    runs over its inputs in ascending order from 0.0, then adds the bias; the samples are
    the innermost loop, so it vectorises across them without changing any sample's
    arithmetic. :func:`forward` is this on one column: a sample gives the same bits alone
    or in a batch.
    """
    N = A.shape[1]
    src = A
    dst = B
    for layer in range(layout.shape[0]):
        n_in = layout[layer, 0]
        n_out = layout[layer, 1]
        act = layout[layer, 2]
        w0 = layout[layer, 3]
        b0 = layout[layer, 4]
        for j in range(n_out):
            row = w0 + j * n_in
            acc = dst[j]
            for n in range(N):
                acc[n] = 0.0
            for i in range(n_in):
                w = params[row + i]
                xi = src[i]
                for n in range(N):
                    acc[n] = acc[n] + w * xi[n]
            b = params[b0 + j]
            for n in range(N):
                acc[n] = _activate(acc[n] + b, act)
        src, dst = dst, src
    return src


@njit(cache=True)
def forward(layout, params, x, buf_a, buf_b, out):
    """Evaluate the network on one input ``x``; write the output into ``out``.

    ``buf_a``/``buf_b`` are scratch vectors at least as long as the widest layer; the work is
    :func:`forward_columns` on a single column.
    """
    A = buf_a.reshape((buf_a.shape[0], 1))
    B = buf_b.reshape((buf_b.shape[0], 1))
    for i in range(layout[0, 0]):
        A[i, 0] = x[i]
    res = forward_columns(layout, params, A, B)
    for j in range(layout[layout.shape[0] - 1, 1]):
        out[j] = res[j, 0]


@njit(cache=True)
def forward_batch(layout, params, X, out):
    """:func:`forward` on every row of ``X`` (n, n_in) into ``out`` (n, n_out)."""
    width = 0
    for layer in range(layout.shape[0]):
        width = max(width, layout[layer, 0], layout[layer, 1])
    a = np.empty(width)
    b = np.empty(width)
    for k in range(X.shape[0]):
        forward(layout, params, X[k], a, b, out[k])


# --------------------------------------------------------------------------- the network object


def _fail(source: str, what: str) -> ValueError:
    return ValueError(f"{source}: {what}")


@dataclass(frozen=True, eq=False)
class PolicyNetwork:
    """A deterministic actor: layer table, parameters, and observation normalisation.

    Attributes
    ----------
    layout
        int64 (n_layers, 5): n_in, n_out, activation code (:data:`ACTIVATIONS`), offset of
        the row-major weight matrix (n_out, n_in) and of the bias in ``params``.
    params
        float64, every weight and bias.
    obs_mean, obs_var
        float64 (n_in,) ``VecNormalize`` statistics, or None without normalisation.
    epsilon, clip_obs
        ``VecNormalize``'s epsilon and clipping bound.
    algo
        The algorithm the actor comes from (informative).
    """

    layout: np.ndarray
    params: np.ndarray
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    epsilon: float = 1e-8
    clip_obs: float = 10.0
    algo: str = "ppo"

    def __post_init__(self) -> None:
        _validate(self, "PolicyNetwork")

    @property
    def n_inputs(self) -> int:
        """Width of the network's input (the observation's length)."""
        return int(self.layout[0, 0])

    @property
    def n_outputs(self) -> int:
        """Width of the network's output (the action's length)."""
        return int(self.layout[-1, 1])

    @property
    def normalize(self) -> bool:
        """Whether observations go through ``VecNormalize`` statistics before the network."""
        return self.obs_mean is not None

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """SB3's ``VecNormalize.normalize_obs`` (float64)."""
        obs = np.asarray(obs, dtype=np.float64)
        if self.obs_mean is None or self.obs_var is None:  # the two come together
            return obs
        return np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Network output (before the [-1, 1] clip) for normalised observations, (n_in,) or (n, n_in)."""
        x = np.asarray(obs, dtype=np.float64)
        single = x.ndim == 1
        X = np.ascontiguousarray(np.atleast_2d(x))
        if X.ndim != 2 or X.shape[1] != self.n_inputs:
            raise ValueError(f"observation of shape {x.shape}; the network takes {self.n_inputs} inputs")
        out = np.empty((X.shape[0], self.n_outputs))
        forward_batch(self.layout, self.params, X, out)
        return out[0] if single else out

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Return the deterministic action in [-1, 1] for raw (unnormalised) observations, as SB3's ``predict``."""
        return np.clip(self(self.normalize_obs(obs)), -1.0, 1.0)

    # ----------------------------------------------------------------- file format

    def to_bytes(self) -> bytes:
        """Serialise the network as ``policy.npz`` bytes (plain arrays: loading it runs no code)."""
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT),
            "algo": np.array(self.algo),
            "layout": self.layout,
            "params": self.params,
            "normalization": np.array([self.epsilon, self.clip_obs]),
        }
        if self.obs_mean is not None:
            arrays["obs_mean"] = self.obs_mean
            arrays["obs_var"] = self.obs_var
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    def save(self, path: str | Path) -> None:
        """Write ``policy.npz`` atomically."""
        atomic_write_bytes(Path(path), self.to_bytes())

    @classmethod
    def load(cls, path: str | Path) -> PolicyNetwork:
        """Read a ``policy.npz`` (no pickle: ``allow_pickle=False``); ValueError on anything malformed."""
        path = Path(path)
        source = str(path)
        size = 0
        try:
            with np.load(path, allow_pickle=False) as f:
                # sizes as the archive declares them (zipfile reads no more): checked before decompressing
                size = sum(info.file_size for info in f.zip.infolist()) if hasattr(f, "zip") else 0
                data = {k: f[k] for k in f.files} if size <= MAX_POLICY_BYTES else {}
        except (OSError, ValueError, EOFError) as exc:
            raise _fail(source, f"not a readable policy file ({exc})") from None
        except Exception as exc:  # zipfile.BadZipFile and the like: malformed data
            raise _fail(source, f"not a readable policy file ({type(exc).__name__}: {exc})") from None
        if size > MAX_POLICY_BYTES:
            raise _fail(source, f"its arrays take {size} bytes once decompressed; at most {MAX_POLICY_BYTES} are read")
        for key in ("format", "layout", "params", "normalization"):
            if key not in data:
                raise _fail(source, f"no {key!r} array")
        if data["format"].shape != () or data["format"].dtype.kind != "U" or str(data["format"]) != FORMAT:
            raise _fail(source, f"format {data['format']!r} is not {FORMAT!r}")
        norm = data["normalization"]
        if norm.dtype.kind != "f" or norm.shape != (2,):
            raise _fail(source, f"'normalization' must be 2 floats, got shape {norm.shape} {norm.dtype}")
        algo = data.get("algo", np.array("unknown"))
        has_mean, has_var = "obs_mean" in data, "obs_var" in data
        if has_mean != has_var:
            raise _fail(source, "obs_mean and obs_var must come together")
        try:
            return cls(
                layout=data["layout"],
                params=data["params"],
                obs_mean=data["obs_mean"] if has_mean else None,
                obs_var=data["obs_var"] if has_var else None,
                epsilon=float(norm[0]),
                clip_obs=float(norm[1]),
                algo=str(algo) if algo.shape == () and algo.dtype.kind == "U" else "unknown",
            )
        except ValueError as exc:
            raise _fail(source, str(exc).removeprefix("PolicyNetwork: ")) from None


def _validate(net: PolicyNetwork, source: str) -> None:
    layout, params = net.layout, net.params
    if not isinstance(layout, np.ndarray) or layout.dtype.kind not in "iu" or layout.ndim != 2:
        raise _fail(source, f"layout must be a 2-D integer array, got {getattr(layout, 'dtype', type(layout))}")
    if layout.shape[1] != _LAYOUT_COLS or not 1 <= layout.shape[0] <= MAX_LAYERS:
        raise _fail(source, f"layout of shape {layout.shape}; expected (1..{MAX_LAYERS}, {_LAYOUT_COLS})")
    if not isinstance(params, np.ndarray) or params.dtype != np.float64 or params.ndim != 1:
        raise _fail(source, "params must be a 1-D float64 array")
    if not np.all(np.isfinite(params)):
        raise _fail(source, "params contain NaN or inf")
    object.__setattr__(net, "layout", np.ascontiguousarray(layout, dtype=np.int64))
    object.__setattr__(net, "params", np.ascontiguousarray(params))
    _validate_layers(net, source)
    _validate_normalization(net, source)


def _validate_layers(net: PolicyNetwork, source: str) -> None:
    """Each layer's width, activation and offsets follow the packed layout of ``params``."""
    expected_offset = 0
    prev_out = None
    for k, (n_in, n_out, act, w0, b0) in enumerate(net.layout.tolist()):
        if not (1 <= n_in <= MAX_WIDTH and 1 <= n_out <= MAX_WIDTH):
            raise _fail(source, f"layer {k} has {n_in} inputs and {n_out} outputs (1..{MAX_WIDTH})")
        if prev_out is not None and n_in != prev_out:
            raise _fail(source, f"layer {k} takes {n_in} inputs but layer {k - 1} gives {prev_out}")
        if act not in ACTIVATIONS.values():
            raise _fail(source, f"layer {k} has activation code {act}; expected one of {ACTIVATIONS}")
        if w0 != expected_offset or b0 != w0 + n_in * n_out:
            raise _fail(source, f"layer {k} offsets ({w0}, {b0}) do not follow the packed layout")
        expected_offset = b0 + n_out
        prev_out = n_out
    if expected_offset != net.params.shape[0]:
        raise _fail(source, f"params has {net.params.shape[0]} values; the layout needs {expected_offset}")


def _validate_normalization(net: PolicyNetwork, source: str) -> None:
    """Check the observation normalization: one finite mean and variance per input, positive epsilon and clip."""
    n_in = int(net.layout[0, 0])
    if net.obs_mean is not None:
        for name in ("obs_mean", "obs_var"):
            v = getattr(net, name)
            if not isinstance(v, np.ndarray) or v.dtype.kind != "f" or v.shape != (n_in,):
                raise _fail(source, f"{name} must be {n_in} floats, got {getattr(v, 'shape', v)}")
            if not np.all(np.isfinite(v)):
                raise _fail(source, f"{name} contains NaN or inf")
            object.__setattr__(net, name, np.ascontiguousarray(v, dtype=np.float64))
        assert net.obs_var is not None  # an array: checked just above
        if np.any(net.obs_var < 0):
            raise _fail(source, "obs_var is negative")
    if not (math.isfinite(net.epsilon) and net.epsilon > 0 and math.isfinite(net.clip_obs) and net.clip_obs > 0):
        raise _fail(source, f"normalization (epsilon {net.epsilon}, clip_obs {net.clip_obs}) must be positive")


# --------------------------------------------------------------------------- export from SB3 (torch)


def _pack(modules, source: str) -> tuple[np.ndarray, np.ndarray]:
    import torch.nn as nn

    layers: list[list[Any]] = []  # [W, b, activation]
    for m in modules:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().cpu().double().numpy()
            b = m.bias.detach().cpu().double().numpy() if m.bias is not None else np.zeros(w.shape[0])
            layers.append([w, b, "identity"])
        elif isinstance(m, (nn.Tanh, nn.ReLU)):
            if not layers or layers[-1][2] != "identity":
                raise ValueError(f"{source}: activation {m} without a linear layer before it")
            layers[-1][2] = "tanh" if isinstance(m, nn.Tanh) else "relu"
        elif isinstance(m, (nn.Identity, nn.Flatten)):
            continue
        else:
            raise ValueError(f"{source}: unsupported layer {type(m).__name__} (Linear, Tanh, ReLU only)")
    if not layers:
        raise ValueError(f"{source}: no linear layer")
    rows, params, offset = [], [], 0
    for w, b, act in layers:
        n_out, n_in = w.shape
        rows.append([n_in, n_out, ACTIVATIONS[act], offset, offset + n_in * n_out])
        params += [w.reshape(-1), b]
        offset += n_in * n_out + n_out
    return np.array(rows, dtype=np.int64), np.concatenate(params)


def network_from_sb3(model: Any, normalizer: Any = None) -> PolicyNetwork:
    """Convert the deterministic actor of an SB3 model (and its ``VecNormalize``) to a :class:`PolicyNetwork`."""
    import torch.nn as nn
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    name = type(model).__name__.lower()
    if getattr(policy, "use_sde", False):
        raise ValueError(f"{name}: gSDE policies are not supported")
    if isinstance(policy, ActorCriticPolicy):  # PPO, A2C: the mean action
        extractor = policy.pi_features_extractor if not policy.share_features_extractor else policy.features_extractor
        modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC: mode = tanh(mu)
        extractor = policy.actor.features_extractor
        modules = [*policy.actor.latent_pi, policy.actor.mu, nn.Tanh()]
    elif hasattr(policy, "actor") and isinstance(getattr(policy.actor, "mu", None), nn.Sequential):  # TD3, DDPG
        extractor = policy.actor.features_extractor
        modules = list(policy.actor.mu)
    else:
        raise ValueError(f"{name}: unsupported policy {type(policy).__name__}")
    if not isinstance(extractor, FlattenExtractor):
        raise ValueError(f"{name}: unsupported features extractor {type(extractor).__name__}")
    space = model.action_space
    if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise ValueError(f"{name}: the action space must be Box(-1, 1), got {space}")
    layout, params = _pack(modules, name)
    mean = var = None
    epsilon, clip_obs = 1e-8, 10.0
    if normalizer is not None and getattr(normalizer, "norm_obs", False):
        mean = np.array(normalizer.obs_rms.mean, dtype=np.float64)
        var = np.array(normalizer.obs_rms.var, dtype=np.float64)
        epsilon, clip_obs = float(normalizer.epsilon), float(normalizer.clip_obs)
    return PolicyNetwork(layout, params, mean, var, epsilon, clip_obs, algo=name)
