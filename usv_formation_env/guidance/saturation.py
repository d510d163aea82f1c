"""Speed-limited NSB: saturate the composed command while keeping the task priorities.

The paper's guidance has no speed limit: while a fleet forms up, eq. (6) commands tens
of metres per second. A vessel's command ``v`` is the sum of one component per task,
highest priority first,

    v = v_O + N_O v_b + N_O N_b v_f      (eq. 6; the augmented form likewise),

and a limit ``max_speed`` is applied by filling the speed budget in that order: each
component is kept whole while it fits into what the components above it left, and the
first one that does not fit is scaled down until the sum reaches the limit; the ones
below it then get nothing. So the obstacle task is met exactly whenever its own
velocity fits the limit, the barycenter task gives way before it, and the formation
task gives way first (several obstacle tasks of one vessel are levels of their own,
closest first). The rule is ours. It follows the task scaling of the Saturation in the
Null Space scheme (Flacco, De Luca and Khatib, ICRA 2012), where a lower-priority task
is scaled down to fit what the higher ones leave, and it keeps the strict order of the
task-priority redundancy resolution (Chiaverini, IEEE Trans. Robot. Automat. 13(3),
1997) on which NSB is built: here with one scale factor per task and vessel, and the
speed of the vessel's command as the only limit.

A command that already fits is returned unchanged, bit for bit, so a limit larger than
every command reproduces the unbounded guidance exactly.

The functions are elementwise (scalars or broadcast arrays, written with
:func:`~usv_formation_env.geometry.select`), so the numpy and the compiled backends run
the same source.
"""

from __future__ import annotations

import numpy as np

from ..geometry import select

__all__ = ["add_within_limit", "fit_scale", "keep_if_fits", "limit_speed"]


def fit_scale(acc_n, acc_e, c_n, c_e, max_speed):
    """Largest s in [0, 1] with |acc + s c| <= max_speed, elementwise.

    ``acc`` is what the higher-priority components already use, with |acc| <=
    max_speed; ``c`` the next component (m/s). s is the positive root of
    |acc + s c|^2 = max_speed^2, taken in the form that does not cancel, or 1 where the
    whole component fits.
    """
    cc = c_n * c_n + c_e * c_e
    ac = acc_n * c_n + acc_e * c_e
    aa = acc_n * acc_n + acc_e * acc_e
    limit_sq = max_speed * max_speed
    room = np.maximum(limit_sq - aa, 0.0)
    root = np.sqrt(ac * ac + cc * room)
    fits = aa + 2.0 * ac + cc <= limit_sq
    # ac >= 0: s = room / (ac + root); ac < 0: s = (root - ac) / cc. Both add positive terms.
    forward = ac >= 0.0
    numerator = select(forward, room, root - ac)
    denominator = select(forward, ac + root, cc)
    safe = denominator > 0.0
    scale = select(safe, numerator / select(safe, denominator, 1.0), 0.0)
    return select(fits, 1.0, np.minimum(scale, 1.0))


def add_within_limit(acc_n, acc_e, budget_left, c_n, c_e, max_speed):
    """One priority level of the saturation, elementwise: (acc + s c, budget still left).

    ``budget_left`` is False once a higher-priority component was scaled down: the
    lower ones then get nothing, even one pointing back inside the limit, which would
    otherwise bend the higher-priority velocity.
    """
    scale = select(budget_left, fit_scale(acc_n, acc_e, c_n, c_e, max_speed), 0.0)
    return acc_n + scale * c_n, acc_e + scale * c_e, budget_left & (scale >= 1.0)


def keep_if_fits(v_n, v_e, acc_n, acc_e, max_speed):
    """The last step of the saturation, elementwise: the command v (m/s) where |v| <= max_speed, else acc.

    ``acc`` is the sum that :func:`add_within_limit` built level by level; a command that
    already fits is passed through unchanged, bit for bit.
    """
    fits = v_n * v_n + v_e * v_e <= max_speed * max_speed
    return select(fits, v_n, acc_n), select(fits, v_e, acc_e)


def limit_speed(velocity: np.ndarray, components: tuple[np.ndarray, ...], max_speed: float | None) -> np.ndarray:
    """The command ``velocity`` (..., 2), m/s, saturated at ``max_speed`` by task priority.

    Args:
        velocity: the unbounded composed command, m/s, shape (..., 2).
        components: the task components that sum to ``velocity`` (up to round-off),
            highest priority first, each of the shape of ``velocity``.
        max_speed: the limit, m/s; None returns ``velocity`` itself.

    Where |velocity| <= max_speed the command is returned unchanged (bit for bit).
    """
    if max_speed is None:
        return velocity
    acc_n = np.zeros(velocity.shape[:-1])
    acc_e = np.zeros(velocity.shape[:-1])
    budget_left = np.ones(velocity.shape[:-1], dtype=bool)
    for component in components:
        c_n, c_e = component[..., 0], component[..., 1]
        acc_n, acc_e, budget_left = add_within_limit(acc_n, acc_e, budget_left, c_n, c_e, max_speed)
    return np.stack(keep_if_fits(velocity[..., 0], velocity[..., 1], acc_n, acc_e, max_speed), axis=-1)
