"""Gymnasium environments (registered by string entry point; importing this is cheap)."""

from __future__ import annotations


def register_envs() -> None:
    """Register ``Arm3DOF-v0`` (idempotent). Called on ``import arm3dof``."""
    # Filled in by the environment issue.
    return None
