"""sin, cos, atan2 and hypot as plain arithmetic, for the compiled loops to vectorise.

The compiled loops of :mod:`usv_formation_env.kernels` advance many vessels with the
same instructions; LLVM turns such a loop into SIMD code (four or eight vessels per
instruction) only if every operation in it has a vector form. numba calls the C
library for ``np.sin``, ``np.cos``, ``np.arctan2`` and ``np.hypot``, which has none (llvmlite's
wheels ship without Intel's SVML), so a single call keeps the whole loop scalar. The
functions here compute the same values from additions, multiplications, divisions,
``rint``/``floor`` and selects, all of which vectorise. :mod:`usv_formation_env.kernels`
compiles the physics and control sources with them in place of numpy's; the numpy
backend keeps numpy's functions. Both are accurate to about one unit in the last place
(``tests/test_vecmath.py`` measures it), so the backends agree to round-off.

Method: Cody-Waite reduction by multiples of pi/2 with pi/2 split in three parts, then
the minimax polynomials of fdlibm's ``__kernel_sin`` / ``__kernel_cos`` on
[-pi/4, pi/4]; atan2 reduces to atan on [0, 1] and uses the rational approximation of
Cephes' ``atan`` (S. L. Moshier). Domain: finite arguments; sin and cos keep their
accuracy for |x| < 2**19 pi/2 (about 8e5 rad: a heading is never unwrapped that far),
lose it gradually beyond, and are meaningless past about 1e15 rad, where the reduction
itself rounds.
Written with :func:`~usv_formation_env.geometry.select` and numpy ufuncs, every
function also runs broadcast over numpy arrays.
"""

from __future__ import annotations

import numpy as np

from .geometry import select

__all__ = ["arctan2", "cos", "hypot", "sin", "sin_cos"]

_TWO_OVER_PI = 6.36619772367581382433e-01
# pi/2 = _PIO2_1 + _PIO2_2 + _PIO2_3 (+ 8.5e-32): the first two parts have 33 significant
# bits, so k * part is exact for |k| < 2**20 and the reduction loses nothing there.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
# fdlibm __kernel_sin: sin(r) = r + r^3 (S1 + r^2 S2 + ... + r^10 S6) on [-pi/4, pi/4].
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
# fdlibm __kernel_cos: cos(r) = 1 - r^2 / 2 + r^4 (C1 + r^2 C2 + ... + r^10 C6).
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
# Cephes atan: atan(t) = t + t z P(z) / Q(z), z = t^2, for |t| <= 0.66.
_P0 = -8.750608600031904122785e-01
_P1 = -1.615753718733365076637e01
_P2 = -7.500855792314704667340e01
_P3 = -1.228866684490136173410e02
_P4 = -6.485021904942025371773e01
_Q0 = 2.485846490142306297962e01
_Q1 = 1.650270098316988542046e02
_Q2 = 4.328810604912902668951e02
_Q3 = 4.853903996359136964868e02
_Q4 = 1.945506571482613964425e02
_PI = 3.14159265358979311600e00
_PIO2 = 1.57079632679489655800e00
_PIO4 = 7.85398163397448278999e-01
_MOREBITS = 6.123233995736765886130e-17  # pi/2 minus its double


def sin_cos(x):
    """(sin x, cos x), elementwise, x in rad (finite)."""
    k = np.rint(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    # Quadrant q = k mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s). Blended with
    # 0/1 weights rather than branches so that the compiled loop stays branch-free.
    q = k - 4.0 * np.floor(0.25 * k)
    half = np.floor(0.5 * q)
    odd = q - 2.0 * half
    sign = 1.0 - 2.0 * half
    return sign * ((1.0 - odd) * s + odd * c), sign * ((1.0 - odd) * c - odd * s)


def sin(x):
    """sin x, elementwise (see :func:`sin_cos`)."""
    return sin_cos(x)[0]


def cos(x):
    """cos x, elementwise (see :func:`sin_cos`)."""
    return sin_cos(x)[1]


def arctan2(y, x):
    """The angle of (x, y) in [-pi, pi], elementwise, as ``np.arctan2`` for finite arguments.

    atan2(0, 0) is 0 and atan2(0, x < 0) is pi with the sign of y's zero, as in numpy.
    """
    ax = np.abs(x)
    ay = np.abs(y)
    big = np.maximum(ax, ay)
    t = np.minimum(ax, ay) / select(big > 0.0, big, 1.0)  # in [0, 1]
    high = t > 0.66
    u = select(high, (t - 1.0) / (t + 1.0), t)
    z = u * u
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    a = select(high, _PIO4, 0.0) + (u * z * p / q + u + select(high, 0.5 * _MOREBITS, 0.0))
    a = select(ay > ax, (_PIO2 - a) + _MOREBITS, a)
    a = select(x < 0.0, (_PI - a) + 2.0 * _MOREBITS, a)
    return np.copysign(a, y)


def hypot(x, y):
    """sqrt(x^2 + y^2), elementwise, without ``np.hypot``'s rescaling.

    Exact to rounding (within an ulp of ``np.hypot``) while x^2 + y^2 neither overflows
    nor underflows, i.e. for |x|, |y| between about 1e-150 and 1e150: speeds and
    distances of vessels.
    """
    return np.sqrt(x * x + y * y)
