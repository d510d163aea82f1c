"""The vectorisable sin, cos, atan2 and hypot match numpy's to a few units in the last place."""

import re

import numpy as np
import pytest

from usv_formation_env import vecmath


def _ulps(value, reference):
    return np.max(np.abs(value - reference) / np.spacing(np.maximum(np.abs(reference), 1e-300)))


@pytest.mark.parametrize("bound", [np.pi / 4, 10.0, 1e3, 8e5])
def test_sin_cos_match_numpy(bound):
    x = np.random.default_rng(0).uniform(-bound, bound, 200_000)
    s, c = vecmath.sin_cos(x)
    # Within 2 ulp of the value, or 2.3e-16 absolute where the value crosses zero.
    np.testing.assert_allclose(s, np.sin(x), rtol=4.5e-16, atol=2.3e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=4.5e-16, atol=2.3e-16)
    assert np.array_equal(vecmath.sin(x), s) and np.array_equal(vecmath.cos(x), c)


def test_sin_cos_at_the_quadrant_boundaries():
    x = np.pi / 4 * np.arange(-16, 17) + np.array([[-1e-12], [0.0], [1e-12]])
    s, c = vecmath.sin_cos(x)
    np.testing.assert_allclose(s, np.sin(x), rtol=4.5e-16, atol=2.3e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=4.5e-16, atol=2.3e-16)
    assert np.allclose(s**2 + c**2, 1.0, rtol=0, atol=5e-16)


@pytest.mark.parametrize("scale", [1e-8, 1.0, 1e4])
def test_arctan2_matches_numpy(scale):
    rng = np.random.default_rng(1)
    y, x = rng.normal(size=(2, 200_000)) * scale
    assert _ulps(vecmath.arctan2(y, x), np.arctan2(y, x)) <= 2.0
    # Along the axes and the diagonals, where the reduction switches branches.
    t = rng.uniform(0.1, 10.0, 1000)
    for dy, dx in [(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1), (0.66, 1), (1, 0.66)]:
        assert _ulps(vecmath.arctan2(dy * t, dx * t), np.arctan2(dy * t, dx * t)) <= 2.0


def test_hypot_matches_numpy_in_its_range():
    rng = np.random.default_rng(3)
    for scale in (1e-100, 1e-3, 1.0, 1e5, 1e100):
        x, y = rng.normal(size=(2, 100_000)) * scale
        assert _ulps(vecmath.hypot(x, y), np.hypot(x, y)) <= 1.0
    assert vecmath.hypot(0.0, -0.0) == 0.0 and vecmath.hypot(-3.0, 4.0) == 5.0


def test_arctan2_signed_zeros_as_numpy():
    for y, x in [(0.0, 0.0), (-0.0, 0.0), (0.0, -1.0), (-0.0, -1.0), (0.0, 2.0), (-0.0, 2.0)]:
        got, want = vecmath.arctan2(np.float64(y), np.float64(x)), np.arctan2(y, x)
        assert got == want and np.signbit(got) == np.signbit(want), (y, x, got, want)


def test_compiled_versions_equal_the_numpy_ones():
    pytest.importorskip("numba")
    import numba

    from usv_formation_env import kernels

    @numba.njit
    def run(x, y, out):
        for k in range(x.shape[0]):
            out[0, k], out[1, k] = kernels._sin_cos(x[k])
            out[2, k] = kernels._arctan2(y[k], x[k])

    rng = np.random.default_rng(2)
    x, y = rng.normal(scale=50.0, size=(2, 10_000))
    out = np.empty((3, x.size))
    run(x, y, out)
    s, c = vecmath.sin_cos(x)
    assert np.array_equal(out[0], s) and np.array_equal(out[1], c)
    assert np.array_equal(out[2], vecmath.arctan2(y, x))


def test_the_advance_loop_compiles_to_simd_without_libm_calls():
    """A libm call (np.cos, np.hypot, ...) in the physics or control source would make it scalar again.

    Compiled as the serial loop, with the kernels' error model: the parallel version (batches of
    ``PARALLEL_MIN_BATCH`` or more) runs this same loop on each chunk of episodes.
    """
    pytest.importorskip("numba")
    import numba

    from usv_formation_env import kernels

    loop = numba.njit(error_model="numpy")(kernels._advance_loop)  # uncached: cached code cannot be inspected
    batch, n = 2, 8
    f, b = np.zeros, np.ones
    loop(
        f((batch, n, 3)), f((batch, n, 3)), f((batch, n)), f((batch, n)), f((batch, n)), f((batch, n, 2)), False,
        f(kernels.NUM_COEFFICIENTS), f(kernels.NUM_GAINS), f((batch, 2)), f((batch, 1, 1, 2, 2)), f((batch, 1)),
        b((batch, 1), dtype=bool), 1, 1, 0.01, 0.01, False, f((0, 0, 2)), f((batch, n, 2)), f((batch, n, n)),
        f((batch, n, 1)), 0, batch,
    )  # fmt: skip
    ir = loop.inspect_llvm(loop.signatures[0])
    declared = set(re.findall(r"declare [^@]*@([\w.]+)", ir))
    libm = {name for name in declared if re.fullmatch(r"(llvm\.)?(a?(sin|cos|tan)h?|atan2|hypot|sincos|exp|log|pow)\b.*", name)}
    assert not libm, f"the advance loop calls {sorted(libm)}"
    assert len(re.findall(r"fmul <\d+ x double>", ir)) > 100  # vessels in SIMD lanes
