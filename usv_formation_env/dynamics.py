"""3-DOF maneuvering model of an underactuated surface vessel (paper eqs. 7-8).

    eta_dot = R(psi) nu                                   (7)
    M nu_dot + N nu = [tau1, 0, tau3] + R(psi)^T w        (8)

eta = [n, e, psi] (m, m, rad) in NED, nu = [u, v, r] (m/s, m/s, rad/s) in the body
frame, tau1 the surge force (N), tau3 the yaw moment (N m), w the environmental
force in NED (N). There is no Coriolis term: the model is linear in nu for a given
heading. State arrays are batch-first, shape (B, n, 3); one implementation serves
every batch size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy import cos, sin

from .config import VesselConfig

__all__ = ["VesselModel", "rk4_step", "state_derivative"]


@dataclass(frozen=True)
class VesselModel:
    """Precomputed matrices of eq. (8), solved for nu_dot = -A nu + B_tau tau + M^-1 f.

    Attributes:
        m_inv: M^-1, shape (3, 3).
        a_matrix: M^-1 N, shape (3, 3).
        b_tau: M^-1 restricted to the actuated DOFs (surge, yaw), shape (3, 2).
    """

    m_inv: np.ndarray
    a_matrix: np.ndarray
    b_tau: np.ndarray

    @classmethod
    def from_config(cls, vessel: VesselConfig) -> VesselModel:
        m = np.asarray(vessel.mass_matrix, dtype=float)
        n = np.asarray(vessel.damping_matrix, dtype=float)
        m_inv = np.linalg.inv(m)
        return cls(m_inv=m_inv, a_matrix=m_inv @ n, b_tau=m_inv[:, [0, 2]])

    @property
    def coefficients(self) -> tuple[float, ...]:
        """The non-zero entries of M^-1 and M^-1 N, in the order :func:`vessel_derivative` takes.

        Surge is decoupled from sway and yaw (validated by the config), so M^-1 and
        M^-1 N share the block structure of M.
        """
        mi, a = self.m_inv, self.a_matrix
        return tuple(
            float(x) for x in (mi[0, 0], mi[1, 1], mi[1, 2], mi[2, 1], mi[2, 2], a[0, 0], a[1, 1], a[1, 2], a[2, 1], a[2, 2])
        )


def vessel_derivative(coef, psi, u, v, r, tau1, tau3, w_n, w_e):
    """Right-hand side of eqs. (7)-(8) for one vessel, elementwise.

    Every argument after ``coef`` (:attr:`VesselModel.coefficients`) is a float or an
    array (all broadcast): heading psi (rad), body velocities u, v (m/s) and r (rad/s),
    surge force tau1 (N), yaw moment tau3 (N m), environmental force w_n, w_e (N, NED).
    The same source runs broadcast over numpy arrays and compiled per vessel by
    :mod:`usv_formation_env.kernels`.

    Returns:
        (n_dot, e_dot, psi_dot, u_dot, v_dot, r_dot).
    """
    mi00, mi11, mi12, mi21, mi22, a00, a11, a12, a21, a22 = coef
    # cos and sin by bare name: the compiled kernels bind them to the vectorisable
    # versions of :mod:`usv_formation_env.vecmath`.
    c = cos(psi)
    s = sin(psi)
    # R(psi)^T w: the NED force seen in the body frame (no yaw moment).
    f_u = c * w_n + s * w_e
    f_v = c * w_e - s * w_n
    return (
        c * u - s * v,
        s * u + c * v,
        r,
        mi00 * (tau1 + f_u) - a00 * u,
        mi11 * f_v + mi12 * tau3 - a11 * v - a12 * r,
        mi21 * f_v + mi22 * tau3 - a21 * v - a22 * r,
    )


def vessel_rk4(coef, north, east, psi, u, v, r, tau1, tau3, w_n, w_e, dt):
    """One classical RK4 step of length dt (s) for one vessel, elementwise, tau held constant.

    A fixed step is deliberate: task switching in the guidance makes the closed-loop
    right-hand side discontinuous, which adaptive solvers handle poorly.

    Returns:
        (north, east, psi, u, v, r) after the step.
    """
    h = 0.5 * dt
    k1 = vessel_derivative(coef, psi, u, v, r, tau1, tau3, w_n, w_e)
    k2 = vessel_derivative(coef, psi + h * k1[2], u + h * k1[3], v + h * k1[4], r + h * k1[5], tau1, tau3, w_n, w_e)
    k3 = vessel_derivative(coef, psi + h * k2[2], u + h * k2[3], v + h * k2[4], r + h * k2[5], tau1, tau3, w_n, w_e)
    k4 = vessel_derivative(coef, psi + dt * k3[2], u + dt * k3[3], v + dt * k3[4], r + dt * k3[5], tau1, tau3, w_n, w_e)
    sixth = dt / 6.0
    return (
        north + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        east + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        psi + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        u + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        v + sixth * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        r + sixth * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
    )


def _columns(eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, ...]:
    """(north, east, psi, u, v, r, tau1, tau3, w_n, w_e) of batch-first arrays, broadcasting per vessel."""
    return (*np.moveaxis(eta, -1, 0), *np.moveaxis(nu, -1, 0), tau[..., 0], tau[..., 1], current[:, None, 0], current[:, None, 1])


def state_derivative(
    model: VesselModel, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Right-hand side of eqs. (7)-(8) for batch-first arrays.

    Args:
        model: precomputed vessel matrices.
        eta: poses [n, e, psi], shape (B, n, 3).
        nu: body velocities [u, v, r], shape (B, n, 3).
        tau: actuator forces [tau1 (N), tau3 (N m)], shape (B, n, 2).
        current: environmental force w in NED (N), shape (B, 2).

    Returns:
        (eta_dot, nu_dot), each of shape (B, n, 3).
    """
    out = vessel_derivative(model.coefficients, *_columns(eta, nu, tau, current)[2:])
    shape = np.broadcast_shapes(*(np.shape(x) for x in out))
    out = [np.broadcast_to(x, shape) for x in out]
    return np.stack(out[:3], axis=-1), np.stack(out[3:], axis=-1)


def rk4_step(
    model: VesselModel, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of length dt (s) for batch-first arrays (see :func:`vessel_rk4`)."""
    out = vessel_rk4(model.coefficients, *_columns(eta, nu, tau, current), dt)
    return np.stack(out[:3], axis=-1), np.stack(out[3:], axis=-1)
