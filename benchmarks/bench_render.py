"""``Arm3DOF-v0``'s ``render_mode="rgb_array"`` frames: the whole figure drawn per frame (before) vs blitting (after).

    python benchmarks/bench_render.py [--frames 200] [--repeats 3]

The same ``--frames`` frames (arm and target poses drawn from a fixed seed) are drawn, in
the same process, by

* **before**: :class:`arm3dof.envs._render.ArmRenderer` with ``blit=False``, one figure kept
  for the episode but drawn whole (3-D panes, grid, ticks, labels, legend, arm) for every
  frame, as ``env.render()`` did until this round;
* **after**: the default renderer, which draws the static part once, keeps it as a
  background and draws only the arm, the target and the time over it per frame;
* **env.step + env.render()**: the default renderer through the environment, one seeded
  episode (random target, actions drawn once from the same seed), the step included.

Prints milliseconds per frame (best of ``--repeats``; the first frame, which builds the
figure, is left out), the ratio, and whether the two renderers' frames are the same bits.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)
from arm3dof.envs._render import ArmRenderer


def _ms_per_frame(renderer: ArmRenderer, frames: list, repeats: int) -> tuple[float, list[np.ndarray]]:
    renderer.render(*frames[0])  # builds the figure (and, blitting, its background) outside the timing
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        images = [renderer.render(*f) for f in frames]
        best = min(best, time.perf_counter() - t0)
    renderer.close()
    return 1e3 * best / len(frames), images


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    env = gym.make("Arm3DOF-v0", reference="random", render_mode="rgb_array")
    params, fps = env.unwrapped.model.params, env.metadata["render_fps"]
    # Random arm and target poses in the joint box, one frame every control period.
    frames = [(rng.uniform(-np.pi, np.pi, 3), rng.uniform(-np.pi, np.pi, 3), k / fps) for k in range(args.frames)]
    actions = rng.uniform(-1.0, 1.0, (args.frames, 3)).astype(np.float32)
    before, old = _ms_per_frame(ArmRenderer("rgb_array", params, fps, blit=False), frames, args.repeats)
    after, new = _ms_per_frame(ArmRenderer("rgb_array", params, fps), frames, args.repeats)
    same = all(np.array_equal(x, y) for x, y in zip(old, new))

    env.reset(seed=0)
    env.render()
    best = np.inf
    for _ in range(args.repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
            env.render()
        best = min(best, time.perf_counter() - t0)
    env.close()
    through_env = 1e3 * best / len(actions)

    print(f"{args.frames} frames of {new[0].shape[1]}x{new[0].shape[0]} px, best of {args.repeats}")
    print(f"  before (whole figure per frame) {before:8.2f} ms/frame")
    print(f"  after  (blitting)               {after:8.2f} ms/frame   ratio {before / after:.1f}x")
    print(f"  env.step + env.render()         {through_env:8.2f} ms/frame")
    print(f"  frames identical bit for bit: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
