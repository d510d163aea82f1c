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
from numpy import arctan2, cos, hypot, sin  # by bare name: the kernels bind them to usv_formation_env.vecmath's

from .config import ControllerConfig
from .geometry import select, wrap_angle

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


def controller_gains(config: ControllerConfig) -> tuple[float, ...]:
    """The controller's parameters as the flat tuple that :func:`course_speed_control` takes."""
    return (
        config.k_p1,
        config.k_i1,
        config.k_p3,
        config.k_i3,
        config.k_d3,
        config.course_lead_gain,
        config.course_lead_speed,
        1.0 if config.surge_speed == "signed" else 0.0,
        max(config.course_speed_threshold, 1e-9),
        config.command_speed_threshold,
        config.surge_integral_limit,
        config.yaw_integral_limit,
        np.inf if config.max_surge_force is None else config.max_surge_force,
        np.inf if config.max_yaw_moment is None else config.max_yaw_moment,
    )


def course_speed_control(gains, psi, u, v, r, cmd_n, cmd_e, surge_int, yaw_int, course_held, dt):
    """The speed/course law for one vessel and one control step, elementwise.

    Args (floats or broadcasting arrays): ``gains`` from :func:`controller_gains`;
    heading psi (rad); body velocities u, v (m/s), r (rad/s); commanded NED velocity
    cmd_n, cmd_e (m/s); the controller state (surge integral (m), yaw integral (rad s),
    held course command (rad)); the control step dt (s). The same source runs broadcast
    over numpy arrays and compiled per vessel by :mod:`usv_formation_env.kernels`.

    Returns:
        (tau1 (N), tau3 (N m), surge integral, yaw integral, course command).
    """
    k_p1, k_i1, k_p3, k_i3, k_d3, lead, lead_speed, signed, threshold, cmd_threshold, surge_lim, yaw_lim, max_tau1, max_tau3 = (
        gains
    )
    speed = hypot(u, v)
    speed_fb = select((signed > 0.5) & (u < 0.0), -speed, speed)
    # Course feedback chi = psi + beta only while the vessel makes headway; the sideslip
    # weight ramps from 0 at u = threshold to 1 at u = 2 threshold so that the measured
    # course is continuous. Drifting sideways or astern, the yaw loop steers the heading.
    weight = np.minimum(np.maximum(u / threshold - 1.0, 0.0), 1.0)
    course = psi + weight * arctan2(v, select(u > 0.0, u, 1.0))

    speed_cmd = hypot(cmd_n, cmd_e)
    # Course lead: steer along v_NSB + k_v (v_NSB - p_dot), p_dot the velocity over ground.
    # Below lead_speed the gain shrinks with the command, so that the lead's effect on the
    # course angle stays bounded (k_v / lead_speed) as the command vanishes.
    c = cos(psi)
    s = sin(psi)
    k_v = lead * np.minimum(speed_cmd / lead_speed, 1.0)
    steer_n = cmd_n + k_v * (cmd_n - (c * u - s * v))
    steer_e = cmd_e + k_v * (cmd_e - (s * u + c * v))
    defined = (speed_cmd > cmd_threshold) & (hypot(steer_n, steer_e) > cmd_threshold)
    course_cmd = select(defined, arctan2(steer_e, steer_n), course_held)

    error = wrap_angle(course_cmd - course)
    speed_error = speed_cmd * 0.5 * (1.0 + cos(error)) - speed_fb
    surge_int = np.minimum(np.maximum(surge_int + dt * speed_error, -surge_lim), surge_lim)
    yaw_int = np.minimum(np.maximum(yaw_int + dt * error, -yaw_lim), yaw_lim)
    tau1 = np.minimum(np.maximum(k_p1 * speed_error + k_i1 * surge_int, -max_tau1), max_tau1)
    tau3 = np.minimum(np.maximum(k_p3 * error + k_i3 * yaw_int - k_d3 * r, -max_tau3), max_tau3)
    return tau1, tau3, surge_int, yaw_int, course_cmd


def maneuvering_control(
    config: ControllerConfig,
    eta: np.ndarray,
    nu: np.ndarray,
    velocity_command: np.ndarray,
    state: ControllerState,
    dt: float,
) -> tuple[np.ndarray, ControllerState]:
    """Forces for one control step and the updated controller state, for batch-first arrays.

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
    tau1, tau3, surge_int, yaw_int, course_cmd = course_speed_control(
        controller_gains(config),
        eta[..., 2],
        nu[..., 0],
        nu[..., 1],
        nu[..., 2],
        velocity_command[..., 0],
        velocity_command[..., 1],
        state.surge_integral,
        state.yaw_integral,
        state.course_command,
        dt,
    )
    new_state = ControllerState(surge_integral=surge_int, yaw_integral=yaw_int, course_command=course_cmd)
    return np.stack([tau1, tau3], axis=-1), new_state
