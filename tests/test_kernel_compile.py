"""The compiled kernels' written-out replacements of numba's generic ``np.roots`` and
``np.searchsorted`` (cheaper to compile) against numpy, and one signature per QFT kernel
(a literal-int call compiles a second copy of a callee on a cold cache)."""

import math

import numba as nb
import numpy as np
import pytest

from hydroqft.qft import _kernels as K


def _polynomials():
    """Random real polynomials, some with trailing zeros (roots at the origin) and inner
    zero coefficients; the leading coefficient is nonzero, as loop_candidate strips it."""
    rng = np.random.default_rng(7)
    for _ in range(400):
        deg = int(rng.integers(1, 9))
        roots = rng.normal(size=deg) * 10.0 ** rng.uniform(-1, 2, deg)
        c = np.poly(roots) * rng.uniform(0.5, 2.0)
        tz = int(rng.integers(0, 3))
        yield np.concatenate([c, np.zeros(tz)]), roots, tz


def test_max_real_root_is_the_largest_real_part_of_numpy_roots():
    n = 0
    for c, roots, tz in _polynomials():
        got = K.max_real_root(np.ascontiguousarray(c), 0)
        ref = np.roots(c).real.max()
        exact = max(roots.max(), 0.0) if tz else roots.max()
        assert got == pytest.approx(ref, rel=1e-6, abs=1e-9 * np.abs(roots).max())
        assert got == pytest.approx(exact, rel=1e-5, abs=1e-7 * np.abs(roots).max())
        n += 1
    assert n == 400


def test_max_real_root_special_cases():
    assert K.max_real_root(np.array([3.0]), 0) == -math.inf           # a constant
    assert K.max_real_root(np.array([1.0, 2.0]), 1) == -1.0           # Routh: stable
    assert math.isnan(K.max_real_root(np.array([1.0, np.nan, 2.0]), 0))
    assert K.max_real_root(np.array([1.0, 2.0]), 0) == -2.0           # s + 2
    assert K.max_real_root(np.array([2.0, 0.0, 0.0]), 0) == 0.0       # 2 s^2: no eigvals
    assert K.max_real_root(np.array([1.0, 3.0, 0.0]), 0) == 0.0       # s (s + 3)
    # (s - 1)(s + 2) s: the origin is not the largest
    assert K.max_real_root(np.array([1.0, 1.0, -2.0, 0.0]), 0) == pytest.approx(1.0)


@nb.njit(cache=False)
def _search(a, v):
    return K._search_left(a, v)


def test_search_left_is_numpy_searchsorted_with_ties_and_nan():
    rng = np.random.default_rng(2)
    for _ in range(200):
        a = np.sort(rng.integers(0, 6, int(rng.integers(0, 12))).astype(float))
        if a.size and rng.random() < 0.3:
            a[-int(rng.integers(1, a.size + 1)):] = np.nan       # NaN sorts last
        for v in (*rng.uniform(-1.0, 7.0, 5), 0.0, 3.0, 5.0, np.nan, -np.inf, np.inf):
            assert _search(a, float(v)) == np.searchsorted(a, v), (a, v)


def _infer(fn, *args):
    """numba's type inference of ``fn`` (a fresh copy, not the cached one) on ``args``:
    it resolves, so compiles or loads, every callee's signature, and compiles nothing
    else (numba 0.6x internals)."""
    from numba.core import compiler, typed_passes
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.registry import cpu_target

    interp = compiler.run_frontend(fn.py_func)
    with global_compiler_lock:
        cpu_target.typing_context.refresh()
        cpu_target.target_context.refresh()
        typed_passes.type_inference_stage(cpu_target.typing_context, cpu_target.target_context,
                                          interp, tuple(nb.typeof(a) for a in args), None)


def test_bound_kernels_compile_their_callees_once():
    """The interval kernels call ``_forbidden`` and ``_emit_allowed`` with int64 counts
    only, never ``Literal[int](0)`` (each such call compiles a second copy of the callee,
    with its sort, on a cold cache)."""
    a = np.ones((2, 3))
    _infer(K.quadratic_bounds, a, a, a, a, np.ones(5), np.ones(2, dtype=np.bool_), 8)
    # intersect_allowed's literal call shows only in numba's full pipeline (SSA form):
    # a fresh compile (0.6 s; quadratic_bounds' would take 5 s)
    b = np.ones((1, 2, 5, 8))
    c = np.ones((1, 2, 5), dtype=np.int64)
    lo, hi, cnt = nb.njit(K.intersect_allowed.py_func)(b, b, c, 8)
    ref = K.intersect_allowed(b, b, c, 8)
    np.testing.assert_array_equal(cnt, ref[2])
    np.testing.assert_array_equal(lo, ref[0])
    for fn in (K._forbidden, K._emit_allowed):
        assert fn.signatures
        kinds = {str(arg) for sig in fn.signatures for arg in sig}
        assert not any(k.startswith("Literal") for k in kinds), (fn, fn.signatures)


def test_prewarm_parts_name_real_jobs_and_kernels():
    """Every job of ``tests/numba_prewarm.py`` is a CLI call or one of its functions, and
    every sentinel kernel has a cache index path (a function of that name in the
    module): a misspelt job would fail silently in the prewarm's subprocess."""
    import numba_prewarm as W

    for sentinels, jobs in W.PARTS.values():
        for module, function in sentinels:
            path = W._index_path(module, function)
            assert path is not None and path.name.startswith(
                f"{module.rsplit('.', 1)[1]}.{function}-"), (module, function)
        for job in jobs:
            assert isinstance(job, list) or job in W.JOBS, job
