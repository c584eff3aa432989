"""The one direct-form-II-transposed (DF2T) realization of a discrete filter.

Every user of a discrete controller or prefilter runs this update: the rig's compiled
loop (:mod:`hydroqft.sim.loop`), :meth:`hydroqft.lti.DiscreteTransferFunction.simulate`
and its steady states, the contact certificate's state-space matrices and its event
replay (:mod:`hydroqft.contact.certificate`), and the exported C code
(:mod:`hydroqft.controllers.c_export`, whose filter functions are :data:`C_SOURCE`).

Coefficients ``b``, ``a`` in ascending powers of ``z^-1``, ``a[0] = 1``, order ``n``;
state ``z`` (length ``>= n``); for every sample, with the state before the update on
the right::

    y       = b_0 e + z_0
    z_i     = (b_(i+1) e - a_(i+1) y) + z_(i+1)      i = 0 .. n-2
    z_(n-1) = b_n e - a_n y

In floating point the middle line is evaluated exactly in that order (two products,
their difference, then the sum), in the compiled kernels, in :data:`C_SOURCE` (compiled
with ``-ffp-contract=off``) and in the steady states, so the rig, the Python filter,
the event replay and the C export agree bit for bit.  (``scipy.signal.lfilter``
evaluates ``(z_(i+1) + b_(i+1) e) - a_(i+1) y``: the same filter, equal to rounding.)
The state-space matrices of :func:`df2t_matrices` describe the same update; iterating
them rounds differently (``A z + B e`` forms other sums), so they agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "C_SOURCE",
    "C_TYPES",
    "df2t_bumpless_state",
    "df2t_exact_steady_state",
    "df2t_matrices",
    "df2t_simulate",
    "df2t_steady_state",
    "filter_dc_gain",
    "filter_has_integrator",
    "filter_run",
    "filter_set_steady",
    "filter_step",
]

#: |sum(a)| below which a filter counts as integrating (bumpless transfer applies)
INTEGRATOR_TOLERANCE = 1e-9


# --------------------------------------------------------------------------- kernels
@njit(cache=True, error_model="numpy")
def filter_step(b, a, n, z, e):
    """One DF2T step of an order-n filter; updates state z in place, returns output.

    Parameters
    ----------
    b, a : ndarray, -
        Numerator and denominator coefficients in powers of z^-1, ``a[0] = 1``.
    n : int
        Filter order.
    z : ndarray, unit of the output
        Filter state (length >= n), updated in place.
    e : float, unit of the input
        Input sample.

    Returns
    -------
    float, unit of the output
        Output sample.
    """
    y = b[0] * e + (z[0] if n > 0 else 0.0)
    for i in range(n - 1):
        z[i] = b[i + 1] * e - a[i + 1] * y + z[i + 1]
    if n > 0:
        z[n - 1] = b[n] * e - a[n] * y
    return y


@njit(cache=True, error_model="numpy")
def filter_set_steady(b, a, n, z, e0, y0):
    """Set z to the steady state with constant input e0 and output y0.

    The sums of :func:`filter_step` from ``z_(n-1)`` down, in its operation order: when
    ``b_0 e0 + z_0 == y0`` exactly, the state is a fixed point of the step.

    Parameters
    ----------
    b, a : ndarray, -
        Numerator and denominator coefficients, ``a[0] = 1``.
    n : int
        Filter order.
    z : ndarray, unit of the output
        Filter state, overwritten.
    e0 : float, unit of the input
        Constant input.
    y0 : float, unit of the output
        Constant output.
    """
    if n == 0:
        return
    z[n - 1] = b[n] * e0 - a[n] * y0
    for i in range(n - 2, -1, -1):
        z[i] = b[i + 1] * e0 - a[i + 1] * y0 + z[i + 1]


@njit(cache=True, error_model="numpy")
def filter_dc_gain(b, a, n):
    """DC gain sum(b) / sum(a) of a discrete filter.

    Parameters
    ----------
    b, a : ndarray, -
        Numerator and denominator coefficients, ``a[0] = 1``.
    n : int
        Filter order.

    Returns
    -------
    float, unit of output per unit of input
        The gain at z = 1 (infinite for an integrator).
    """
    sb = 0.0
    sa = 0.0
    for i in range(n + 1):
        sb += b[i]
        sa += a[i]
    return sb / sa


@njit(cache=True, error_model="numpy")
def filter_has_integrator(a, n):
    """Whether ``|sum(a)| < 1e-9``: a pole at z = 1, the filters bumpless transfer holds.

    Parameters
    ----------
    a : ndarray, -
        Denominator coefficients, ``a[0] = 1``.
    n : int
        Filter order.

    Returns
    -------
    bool
        True for an integrating filter.
    """
    s = 0.0
    for i in range(n + 1):
        s += a[i]
    return abs(s) < INTEGRATOR_TOLERANCE


@njit(cache=True, error_model="numpy")
def filter_run(b, a, n, z, e, y):
    """:func:`filter_step` over every sample of ``e``; outputs into ``y``, z updated.

    Parameters
    ----------
    b, a : ndarray, -
        Numerator and denominator coefficients, ``a[0] = 1``.
    n : int
        Filter order.
    z : ndarray, unit of the output
        Filter state, updated in place.
    e : ndarray, unit of the input
        Input samples.
    y : ndarray, unit of the output
        Output samples (same length as ``e``), filled in place.
    """
    for k in range(e.shape[0]):
        y[k] = filter_step(b, a, n, z, e[k])


# --------------------------------------------------------------------------- arrays
def _coefficients(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    b = np.ascontiguousarray(b, dtype=float)
    a = np.ascontiguousarray(a, dtype=float)
    if b.shape != a.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"b and a must be 1-D of equal length, got {b.shape} and {a.shape}")
    return b, a, a.size - 1


def df2t_simulate(b: np.ndarray, a: np.ndarray, e: np.ndarray,
                  zi: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run the filter over ``e`` with :func:`filter_step` (the rig's kernel).

    Parameters
    ----------
    b, a : array_like
        Coefficients in ascending powers of ``z^-1``, equal length ``n + 1``, ``a[0] = 1``.
    e : array_like, unit of the input
        Input samples (1-D).
    zi : array_like, optional, unit of the output
        Initial state, length ``n``; zeros by default.

    Returns
    -------
    y : ndarray, unit of the output
        Output samples.
    zf : ndarray, unit of the output
        Final state.
    """
    b, a, n = _coefficients(b, a)
    e = np.ascontiguousarray(e, dtype=float)
    z = np.zeros(n) if zi is None else np.array(zi, dtype=float)
    y = np.empty(e.size)
    filter_run(b, a, n, z, e, y)
    return y, z


def df2t_steady_state(b: np.ndarray, a: np.ndarray, e0: float, y0: float) -> np.ndarray:
    """State with constant input ``e0`` and output ``y0``, as the rig sets it
    (:func:`filter_set_steady`).

    Parameters
    ----------
    b, a : array_like
        Filter coefficients in powers of z^-1, ``a[0] = 1``.
    e0 : float
        Constant input (the unit of the filter's input).
    y0 : float
        Constant output (the unit of the filter's output).

    Returns
    -------
    ndarray
        The state vector (length n).
    """
    b, a, n = _coefficients(b, a)
    z = np.zeros(n)
    filter_set_steady(b, a, n, z, float(e0), float(y0))
    return z


def df2t_bumpless_state(b: np.ndarray, a: np.ndarray, y0: float) -> np.ndarray:
    """State that, with zero input, holds the output at ``y0``: the rig's bumpless map.

    ``df2t_steady_state(b, a, 0, y0)``; meaningful for an integrating filter
    (:func:`filter_has_integrator`).

    Parameters
    ----------
    b, a : array_like
        Filter coefficients in powers of z^-1, ``a[0] = 1``.
    y0 : float
        Output to hold (the unit of the filter's output).

    Returns
    -------
    ndarray
        The state vector (length n).
    """
    return df2t_steady_state(b, a, 0.0, y0)


def df2t_exact_steady_state(b: np.ndarray, a: np.ndarray, e0: float, y0: float,
                            search_ulps: int = 1024) -> np.ndarray | None:
    """A steady state that is an *exact* fixed point of :func:`filter_step`.

    Tries the output levels ``y0``, then ``y0`` moved by 1, 2, ... ``search_ulps`` ulps
    up and down, and returns the first :func:`df2t_steady_state` ``z`` with
    ``b_0 e0 + z_0 == y`` exactly: from it the step reproduces ``y`` and ``z`` bit for
    bit, so a filter with repeated poles at z = 1 holds its output constant.

    Parameters
    ----------
    b, a : array_like
        Filter coefficients in powers of z^-1, ``a[0] = 1``.
    e0 : float
        Constant input.
    y0 : float
        Wanted constant output.
    search_ulps : int, optional
        How far (in ulps of ``y0``) to search.

    Returns
    -------
    ndarray or None
        The state, or None when no exact fixed point lies within ``search_ulps``.
    """
    b, a, n = _coefficients(b, a)
    e0, y0 = float(e0), float(y0)
    z = np.zeros(n)
    b0e = float(b[0]) * e0

    def candidates():
        yield y0
        up = down = y0
        for _ in range(int(search_ulps)):
            up = math.nextafter(up, math.inf)
            down = math.nextafter(down, -math.inf)
            yield up
            yield down

    for y in candidates():
        filter_set_steady(b, a, n, z, e0, y)
        if n == 0 or b0e + float(z[0]) == y:
            return z.copy()
    return None


def df2t_matrices(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, ...]:
    """State-space (A, B, C, D) of the DF2T update, in its state coordinates.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator coefficients in powers of z^-1, ``a[0] = 1``, equal
        length n + 1 (as :func:`hydroqft.lti.discretize` returns them).

    Returns
    -------
    tuple of ndarray
        ``A`` (n, n), ``B`` (n,), ``C`` (n,), ``D`` (float) with ``z[k+1] = A z + B e``,
        ``y = C z + D e``: the update of :func:`filter_step` (equal to rounding).
    """
    b = np.asarray(b, float)
    a = np.asarray(a, float)
    n = a.size - 1
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -a[1:]
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    B = b[1:] - a[1:] * b[0]
    C = np.zeros(n)
    if n:
        C[0] = 1.0
    return A, B, C, float(b[0])


# --------------------------------------------------------------------------- C text
#: C99 type of one filter; needs ``hqft_real`` and ``HQFT_MAX_ORDER`` defined before it
C_TYPES = """\
typedef struct {
    int n;                              /* order */
    const hqft_real *b, *a;             /* numerator, denominator (a[0] = 1) */
    hqft_real z[HQFT_MAX_ORDER];        /* state */
} hqft_filter;

hqft_real hqft_filter_step(hqft_filter *f, hqft_real e);
void hqft_filter_set_steady(hqft_filter *f, hqft_real e0, hqft_real y0);
"""

#: C99 text of :func:`filter_step`, :func:`filter_set_steady`, :func:`filter_dc_gain` and
#: :func:`filter_has_integrator`, operation for operation (build with -ffp-contract=off)
C_SOURCE = """\
hqft_real hqft_filter_step(hqft_filter *f, hqft_real e)
{
    int i, n = f->n;
    hqft_real y = f->b[0] * e + (n > 0 ? f->z[0] : (hqft_real)0);
    for (i = 0; i < n - 1; ++i)
        f->z[i] = f->b[i + 1] * e - f->a[i + 1] * y + f->z[i + 1];
    if (n > 0)
        f->z[n - 1] = f->b[n] * e - f->a[n] * y;
    return y;
}

void hqft_filter_set_steady(hqft_filter *f, hqft_real e0, hqft_real y0)
{
    int i, n = f->n;
    if (n == 0) return;
    f->z[n - 1] = f->b[n] * e0 - f->a[n] * y0;
    for (i = n - 2; i >= 0; --i)
        f->z[i] = f->b[i + 1] * e0 - f->a[i + 1] * y0 + f->z[i + 1];
}

static hqft_real filter_dc(const hqft_filter *f)
{
    int i;
    hqft_real sb = 0, sa = 0;
    for (i = 0; i <= f->n; ++i) { sb += f->b[i]; sa += f->a[i]; }
    return sb / sa;
}

static int has_integrator(const hqft_filter *f)
{
    int i;
    hqft_real s = 0;
    for (i = 0; i <= f->n; ++i) s += f->a[i];
    return (s < 0 ? -s : s) < 1e-9;
}
"""
