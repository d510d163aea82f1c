"""Actions of the RL adapters: encoding and decoding, batched, numpy only.

Every action is a float32 vector in [-1, 1]^2 per vessel; these functions map it to the
command of the simulation core and back. There is one decoding function per action
mode, and the NSB baseline reaches the simulation through exactly the same functions
as a learned policy:

- velocity: :func:`velocity_to_action` encodes an NED velocity (m/s) as the action
  ``v / velocity_scale``; :func:`action_to_velocity` decodes it. A velocity whose
  larger component exceeds ``velocity_scale`` is shrunk along its own direction (the
  course is kept, the speed saturates) so that it fits the box.
- residual: :func:`residual_to_velocity` decodes ``action_to_velocity(nsb_action) +
  residual_scale * residual``, where ``nsb_action = velocity_to_action(v_NSB)`` is the
  action the NSB baseline sends in the velocity mode. With a zero residual the command
  is therefore bit for bit the NSB baseline's (adding 0.0 changes no float64 value but
  the sign of a zero, and :func:`velocity_to_action` returns no negative zeros).
- thrust: :func:`action_to_thrust` scales [surge, yaw] to [tau1 (N), tau3 (N m)].

Frames (``EnvConfig.action_frame``): a velocity or residual action is given in NED
(``psi`` None, the default) or in the vessel's heading frame, the frame of the
observations (x forward along the hull, y to starboard; ``psi`` the headings, rad).
A heading-frame action is rotated to NED by R(psi) after scaling; an NED velocity is
rotated to the heading frame by R(psi)^T before it is scaled and saturated, so the box
and the saturation are those of the action's own frame. The NSB part of a residual
command stays in NED whatever the frame: only the agent's residual is rotated, and a
zero residual still reproduces the NSB command bit for bit.
"""

from __future__ import annotations

import numpy as np

from .observation import heading_frame, ned_velocity

__all__ = ["action_to_thrust", "action_to_velocity", "residual_to_velocity", "velocity_to_action"]


def _rotate(vector: np.ndarray, psi: np.ndarray | None, rotation) -> np.ndarray:
    """``rotation(cos psi, sin psi, x, y)`` of the vectors (..., 2) as (..., 2); ``psi`` None: ``vector`` itself."""
    if psi is None:
        return vector
    psi = np.asarray(psi, dtype=float)
    x, y = rotation(np.cos(psi), np.sin(psi), vector[..., 0], vector[..., 1])
    return np.stack([x, y], axis=-1)


def velocity_to_action(velocity: np.ndarray, velocity_scale: float, psi: np.ndarray | None = None) -> np.ndarray:
    """The velocity action commanding ``velocity`` (NED, m/s, (..., 2)), float32 in [-1, 1].

    Saturation keeps the direction: the vector is divided by its largest component
    when that exceeds ``velocity_scale`` (m/s). ``psi`` (headings, rad, (...)): the
    action in the heading frame, R(psi)^T ``velocity``; None: in NED.
    """
    scaled = _rotate(np.asarray(velocity, dtype=float), psi, heading_frame) / velocity_scale
    # Dividing by 1.0 where the peak is within the box changes no value; after the
    # division every component lies in [-1, 1], and so does its float32 rounding.
    scaled /= np.maximum(np.abs(scaled).max(axis=-1, keepdims=True), 1.0)
    return scaled.astype(np.float32) + np.float32(0.0)  # -0.0 -> +0.0: see the module docstring


def action_to_velocity(action: np.ndarray, velocity_scale: float, psi: np.ndarray | None = None) -> np.ndarray:
    """NED velocity command, m/s, float64 (..., 2), of a velocity action (float32, (..., 2)).

    ``psi`` (headings, rad, (...)): the action is in the heading frame and is rotated
    by R(psi); None: it is in NED.
    """
    return _rotate(np.asarray(action, dtype=np.float32).astype(np.float64) * velocity_scale, psi, ned_velocity)


def residual_to_velocity(
    nsb_action: np.ndarray,
    residual: np.ndarray,
    velocity_scale: float,
    residual_scale: float,
    psi: np.ndarray | None = None,
) -> np.ndarray:
    """NED velocity command, m/s, (..., 2): the NSB action's velocity plus the scaled residual.

    Args:
        nsb_action: :func:`velocity_to_action` of the NSB command, float32 (..., 2).
        residual: the agent's residual action, float32 in [-1, 1], (..., 2).
        velocity_scale: m/s per unit of velocity action.
        residual_scale: m/s per unit of residual action.
        psi: headings, rad, (...), for a residual in the heading frame; None: in NED.
    """
    return action_to_velocity(nsb_action, velocity_scale) + action_to_velocity(residual, residual_scale, psi)


def action_to_thrust(action: np.ndarray, surge_limit: float, yaw_limit: float) -> np.ndarray:
    """[tau1 (N), tau3 (N m)], float64 (..., 2), of a thrust action in [-1, 1]^2."""
    a = np.asarray(action, dtype=np.float32).astype(np.float64)
    return a * np.array([surge_limit, yaw_limit])
