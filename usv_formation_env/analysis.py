"""Linear analysis of station keeping in a current: why the yaw loop needs more than the paper's gains.

A vessel that holds station against a constant force w under a proportional velocity
command v_NSB = lambda (p* - p) settles |w| / (k_p1 lambda) downstream of p*, at rest and
facing into w. :func:`station_keeping_eigenvalues` linearises the closed loop (vessel
dynamics, eqs. 7-8, and the maneuvering controller, Sec. II-B) about that equilibrium by
central differences and returns its eigenvalues; a positive real part means the vessel
cannot hold station and ends up circling its set-point.
"""

from __future__ import annotations

import numpy as np

from .config import ControllerConfig, VesselConfig
from .control import ControllerState, maneuvering_control
from .dynamics import VesselModel, state_derivative

__all__ = ["oscillatory_damping_ratio", "station_keeping_eigenvalues"]


def _closed_loop(x: np.ndarray, controller: ControllerConfig, model: VesselModel, current: np.ndarray, gain: float) -> np.ndarray:
    """x = [n, e, psi, u, v, r, int(e)]; the set-point is the origin."""
    eta, nu = x[None, None, 0:3], x[None, None, 3:6]
    command = -gain * eta[..., :2]
    zeros = np.zeros((1, 1))
    state = ControllerState(surge_integral=zeros, yaw_integral=np.array([[x[6]]]), course_command=eta[..., 2].copy())
    probe = 1.0e-6  # s: the integral's rate is its increment over a vanishing step
    tau, after = maneuvering_control(controller, eta, nu, command, state, probe)
    eta_dot, nu_dot = state_derivative(model, eta, nu, tau, current[None])
    yaw_rate = (after.yaw_integral - state.yaw_integral)[0, 0] / probe
    return np.concatenate([eta_dot[0, 0], nu_dot[0, 0], [yaw_rate]])


def station_keeping_eigenvalues(
    controller: ControllerConfig,
    vessel: VesselConfig | None = None,
    current: tuple[float, float] = (-10.0, -30.0),
    gain: float = 1.0,
) -> np.ndarray:
    """Eigenvalues (1/s) of the station-keeping closed loop linearised at its equilibrium.

    Args:
        controller: maneuvering controller under study (requires k_i1 = 0, as in the paper).
        vessel: vessel parameters (default: the paper's).
        current: constant environmental force w in NED, N.
        gain: lambda of the velocity command v = lambda (p* - p), 1/s (1 for NSB with
            identity gains).
    """
    if controller.k_i1 != 0.0:
        raise ValueError("station_keeping_eigenvalues assumes k_i1 = 0 (the paper's surge loop)")
    model = VesselModel.from_config(vessel if vessel is not None else VesselConfig())
    w = np.asarray(current, dtype=float)
    heading = float(np.arctan2(-w[1], -w[0]))
    offset = np.linalg.norm(w) / (controller.k_p1 * gain)
    x = np.array([-offset * np.cos(heading), -offset * np.sin(heading), heading, 0.0, 0.0, 0.0, 0.0])
    step = 1.0e-6
    jac = np.zeros((7, 7))
    for _ in range(20):  # Newton refinement of the equilibrium (it starts within round-off)
        f0 = _closed_loop(x, controller, model, w, gain)
        for j in range(7):
            dx = np.zeros(7)
            dx[j] = step
            jac[:, j] = (_closed_loop(x + dx, controller, model, w, gain) - _closed_loop(x - dx, controller, model, w, gain)) / (
                2 * step
            )
        delta = np.linalg.lstsq(jac, -f0, rcond=None)[0]
        x = x + delta
        if np.max(np.abs(delta)) < 1e-12:
            break
    return np.linalg.eigvals(jac)


def oscillatory_damping_ratio(eigenvalues: np.ndarray) -> float:
    """Smallest damping ratio -Re/|lambda| over the oscillatory eigenvalues (1.0 if none)."""
    osc = eigenvalues[np.abs(eigenvalues.imag) > 1e-6]
    if osc.size == 0:
        return 1.0
    return float(np.min(-osc.real / np.abs(osc)))
