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


def state_derivative(
    model: VesselModel, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Right-hand side of eqs. (7)-(8).

    Args:
        model: precomputed vessel matrices.
        eta: poses [n, e, psi], shape (B, n, 3).
        nu: body velocities [u, v, r], shape (B, n, 3).
        tau: actuator forces [tau1 (N), tau3 (N m)], shape (B, n, 2).
        current: environmental force w in NED (N), shape (B, 2).

    Returns:
        (eta_dot, nu_dot), each of shape (B, n, 3).
    """
    c = np.cos(eta[..., 2])
    s = np.sin(eta[..., 2])
    u, v = nu[..., 0], nu[..., 1]
    eta_dot = np.stack([c * u - s * v, s * u + c * v, nu[..., 2]], axis=-1)
    w_n = current[:, None, 0]
    w_e = current[:, None, 1]
    # R(psi)^T w: the NED force seen in the body frame (no yaw moment).
    f_body = np.stack([c * w_n + s * w_e, -s * w_n + c * w_e], axis=-1)
    nu_dot = -nu @ model.a_matrix.T + tau @ model.b_tau.T + f_body @ model.m_inv[:, :2].T
    return eta_dot, nu_dot


def rk4_step(
    model: VesselModel, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, current: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """One classical fixed-step RK4 step of length dt (s), tau held constant.

    A fixed step is deliberate: task switching in the guidance makes the closed-loop
    right-hand side discontinuous, which adaptive solvers handle poorly.
    """
    k1e, k1n = state_derivative(model, eta, nu, tau, current)
    h = 0.5 * dt
    k2e, k2n = state_derivative(model, eta + h * k1e, nu + h * k1n, tau, current)
    k3e, k3n = state_derivative(model, eta + h * k2e, nu + h * k2n, tau, current)
    k4e, k4n = state_derivative(model, eta + dt * k3e, nu + dt * k3n, tau, current)
    sixth = dt / 6.0
    eta_next = eta + sixth * (k1e + 2.0 * k2e + 2.0 * k3e + k4e)
    nu_next = nu + sixth * (k1n + 2.0 * k2n + 2.0 * k3n + k4n)
    return eta_next, nu_next
