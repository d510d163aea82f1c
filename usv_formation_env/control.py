"""Speed/course maneuvering controller (paper Section II-B).

Turns the NSB velocity command v_NSB (NED, m/s) of each vessel into the surge force
tau1 and yaw moment tau3:

    U_d  = U_NSB (1 + cos(chi_NSB - chi)) / 2
    tau1 = k_p1 (U_d - U) + k_i1 int(U_d - U) dt
    tau3 = k_p3 e + k_i3 int(e) dt - k_d3 r,        e = wrap(chi_NSB - chi)

What the paper leaves implicit, and what this implementation does (each a field of
:class:`~usv_formation_env.config.ControllerConfig`):

- U is fed back signed, sign(u) |[u, v]|: with U >= 0 as printed, a vessel pushed
  astern by the current gets more astern thrust and diverges (``surge_speed``).
- chi = psi + atan2(v, u) is undefined at rest; the sideslip is weighted in only as
  the surge speed u rises past ``course_speed_threshold``, so a vessel that holds
  station, drifts sideways or astern steers its heading psi and does not turn round
  to chase its own drift.
- The course command is the direction of v_NSB + k_v (v_NSB - p_dot)
  (``course_lead_gain`` k_v; 0 is the paper's law). Steering only by heading, an
  underactuated hull in a current has almost no damping of its sideways drift: station
  keeping is unstable with the paper's yaw gains and lightly damped with any others
  (:mod:`usv_formation_env.analysis`); the lead term supplies that damping.
- chi_NSB is undefined for a vanishing command; below ``command_speed_threshold`` the
  last course command is held.
- The derivative acts on r (chi_dot without the sideslip-rate noise); the integrals
  accumulate the wrapped error and are bounded.
- Optional actuator limits saturate tau (off by default, as in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ControllerConfig
from .geometry import wrap_angle

__all__ = ["ControllerState", "initial_controller_state", "maneuvering_control"]


@dataclass(frozen=True)
class ControllerState:
    """Internal states of the maneuvering controllers, each of shape (B, n).

    Attributes:
        surge_integral: int(U_d - U) dt, m.
        yaw_integral: int(e) dt, rad s.
        course_command: last well-defined chi_NSB, rad.
    """

    surge_integral: np.ndarray
    yaw_integral: np.ndarray
    course_command: np.ndarray


def initial_controller_state(eta: np.ndarray) -> ControllerState:
    """Zero integrals; the held course command starts at the current heading."""
    zeros = np.zeros(eta.shape[:-1])
    return ControllerState(surge_integral=zeros, yaw_integral=zeros.copy(), course_command=eta[..., 2].copy())


def maneuvering_control(
    config: ControllerConfig,
    eta: np.ndarray,
    nu: np.ndarray,
    velocity_command: np.ndarray,
    state: ControllerState,
    dt: float,
) -> tuple[np.ndarray, ControllerState]:
    """Forces for one control step and the updated controller state.

    Args:
        config: controller gains and options.
        eta: poses [n, e, psi], shape (B, n, 3).
        nu: body velocities [u, v, r], shape (B, n, 3).
        velocity_command: desired NED velocity v_NSB, m/s, shape (B, n, 2).
        state: controller state before the step.
        dt: control step, s (the integrals advance by explicit Euler).

    Returns:
        tau of shape (B, n, 2) as [tau1 (N), tau3 (N m)], and the new state.
    """
    u, v, r = nu[..., 0], nu[..., 1], nu[..., 2]
    psi = eta[..., 2]
    speed = np.hypot(u, v)
    if config.surge_speed == "signed":
        speed_fb = np.where(u < 0.0, -speed, speed)
    else:
        speed_fb = speed
    # Course feedback chi = psi + beta only while the vessel makes headway; the sideslip
    # weight ramps from 0 at u = threshold to 1 at u = 2 threshold so that the measured
    # course is continuous. Drifting sideways or astern, the yaw loop steers the heading.
    threshold = config.course_speed_threshold
    weight = np.clip(u / threshold - 1.0, 0.0, 1.0) if threshold > 0.0 else (u > 0.0).astype(float)
    course = psi + weight * np.arctan2(v, np.where(u > 0.0, u, 1.0))

    speed_cmd = np.hypot(velocity_command[..., 0], velocity_command[..., 1])
    steer = velocity_command
    if config.course_lead_gain > 0.0:
        c, s = np.cos(psi), np.sin(psi)
        ground = np.stack([c * u - s * v, s * u + c * v], axis=-1)
        steer = velocity_command + config.course_lead_gain * (velocity_command - ground)
    defined = np.hypot(steer[..., 0], steer[..., 1]) > config.command_speed_threshold
    course_cmd = np.where(defined, np.arctan2(steer[..., 1], steer[..., 0]), state.course_command)

    error = wrap_angle(course_cmd - course)
    speed_des = speed_cmd * 0.5 * (1.0 + np.cos(error))
    speed_error = speed_des - speed_fb

    surge_int = np.clip(state.surge_integral + dt * speed_error, -config.surge_integral_limit, config.surge_integral_limit)
    yaw_int = np.clip(state.yaw_integral + dt * error, -config.yaw_integral_limit, config.yaw_integral_limit)

    tau1 = config.k_p1 * speed_error + config.k_i1 * surge_int
    tau3 = config.k_p3 * error + config.k_i3 * yaw_int - config.k_d3 * r
    if config.max_surge_force is not None:
        tau1 = np.clip(tau1, -config.max_surge_force, config.max_surge_force)
    if config.max_yaw_moment is not None:
        tau3 = np.clip(tau3, -config.max_yaw_moment, config.max_yaw_moment)
    new_state = ControllerState(surge_integral=surge_int, yaw_integral=yaw_int, course_command=course_cmd)
    return np.stack([tau1, tau3], axis=-1), new_state
