"""Exact sampling of continuous state-space models: the block-matrix exponential.

For ``x' = A x + B u`` and a sampling interval ``T`` the exact discrete model
over one interval follows from one matrix exponential of a block matrix
(Van Loan 1978):

* zero-order hold (``u`` constant over the interval)::

      expm([[A T, B T], [0, 0]]) = [[A_d, B_d], [0, I]]
      x[k+1] = A_d x[k] + B_d u[k]

* first-order hold (``u`` linear between samples)::

      expm([[A T, B T, 0], [0, 0, I], [0, 0, 0]]) = [[A_d, G_0, G_1], ...]
      x[k+1] = A_d x[k] + (G_0 - G_1) u[k] + G_1 u[k+1]

This is the one place hydroqft forms these block matrices; the step response of
:class:`~hydroqft.lti.TransferFunction`, :func:`~hydroqft.lti.c2d` with
``method="zoh"``, the Golubev estimator's uneven-grid simulation and the contact
loop's sampled plant all call it.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy import linalg

__all__ = ["foh_matrices", "uniform_step_response", "zoh_matrices"]


def _system(A: ArrayLike, B: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    if B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise ValueError(f"B must have {A.shape[0]} rows, got shape {B.shape}")
    return A, B


def _intervals(T: ArrayLike) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.ndim > 1:
        raise ValueError(f"T must be a number or a 1-D array of intervals, got shape {T.shape}")
    if not np.all(np.isfinite(T)) or np.any(T < 0):
        raise ValueError("T must be finite and >= 0")
    return T


def zoh_matrices(A: ArrayLike, B: ArrayLike, T: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold sampled ``(A_d, B_d)`` of ``x' = A x + B u``.

    ``A_d = e^{A T}`` and ``B_d = int_0^T e^{A s} ds B`` from one
    ``scipy.linalg.expm`` of the block matrix ``[[A T, B T], [0, 0]]``: exact
    for an input held constant over each interval.

    Parameters
    ----------
    A : array_like, 1/s
        State matrix, shape ``(n, n)``.
    B : array_like
        Input matrix, shape ``(n, m)`` (a 1-D array is one column).
    T : float or array_like, s
        Sampling interval; a 1-D array of intervals gives one pair per interval
        (one batched ``expm`` over the stack of block matrices).

    Returns
    -------
    A_d : numpy.ndarray
        Shape ``(n, n)``, or ``(len(T), n, n)`` for an array ``T``.
    B_d : numpy.ndarray
        Shape ``(n, m)``, or ``(len(T), n, m)``.

    Examples
    --------
    First-order lag ``x' = -a x + a u`` sampled at ``T``:
    ``A_d = exp(-a T)``, ``B_d = 1 - exp(-a T)``.

    >>> Ad, Bd = zoh_matrices([[-2.0]], [[2.0]], 0.1)
    >>> bool(np.isclose(Ad[0, 0], np.exp(-0.2)) and np.isclose(Bd[0, 0], 1 - np.exp(-0.2)))
    True
    """
    A, B = _system(A, B)
    T = _intervals(T)
    n, m = B.shape
    M = np.zeros((*T.shape, n + m, n + m))
    M[..., :n, :n] = A * T[..., None, None]
    M[..., :n, n:] = B * T[..., None, None]
    E = linalg.expm(M)
    return E[..., :n, :n], E[..., :n, n:]


def foh_matrices(
    A: ArrayLike, B: ArrayLike, T: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order-hold (triangle-hold) sampled matrices of ``x' = A x + B u``.

    For an input linear between the samples ``u[k]`` and ``u[k+1]``,
    ``x[k+1] = A_d x[k] + B_0 u[k] + B_1 u[k+1]`` exactly; the three matrices
    come from one ``scipy.linalg.expm`` of ``[[A T, B T, 0], [0, 0, I], [0, 0, 0]]``.

    Parameters
    ----------
    A : array_like, 1/s
        State matrix, shape ``(n, n)``.
    B : array_like
        Input matrix, shape ``(n, m)`` (a 1-D array is one column).
    T : float or array_like, s
        Sampling interval, or a 1-D array of intervals (batched ``expm``).

    Returns
    -------
    A_d : numpy.ndarray
        Shape ``(n, n)``, or ``(len(T), n, n)``.
    B_0 : numpy.ndarray
        Weight of ``u[k]``, shape ``(n, m)`` or ``(len(T), n, m)``.
    B_1 : numpy.ndarray
        Weight of ``u[k+1]``, same shape as ``B_0``.
    """
    A, B = _system(A, B)
    T = _intervals(T)
    n, m = B.shape
    M = np.zeros((*T.shape, n + 2 * m, n + 2 * m))
    M[..., :n, :n] = A * T[..., None, None]
    M[..., :n, n:n + m] = B * T[..., None, None]
    M[..., n:n + m, n + m:] = np.eye(m)
    E = linalg.expm(M)
    B1 = E[..., :n, n + m:]
    return E[..., :n, :n], E[..., :n, n:n + m] - B1, B1


@njit(cache=True)
def _zoh_unit_steps(x0: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, n_steps: int
                    ) -> np.ndarray:
    """``x[i] = x[i-1] Ad + Bd`` (row vectors) from ``x[0] = x0``: ``np.dot`` is the same
    BLAS product as numpy's ``@`` there, so the states equal scipy's loop bit for bit."""
    xout = np.empty((n_steps, x0.size))
    xout[0] = x0
    for i in range(1, n_steps):
        xout[i] = np.dot(xout[i - 1], Ad) + Bd
    return xout


def uniform_step_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                          t: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The response to a unit step on a uniform grid from ``t[0] = 0``, as
    ``scipy.signal.lsim((A, B, C, D), ones, t, X0=x0, interp=False)`` computes it.

    The same block exponential (of the transposed ``[[A dt, B dt], [0, 0]]``), the same
    recursion and the same output sum as scipy's zero-order-hold branch, with the time
    loop compiled: equal to lsim bit for bit (tested), about 100x faster on a few
    thousand samples, where scipy steps through the samples in Python.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        A single-input, single-output state-space model (``B`` ``(n, 1)``, ``C``
        ``(1, n)``, ``D`` ``(1, 1)``).
    t : numpy.ndarray, s
        At least two uniformly spaced times, ``t[0] = 0``.
    x0 : numpy.ndarray
        State at ``t = 0``.

    Returns
    -------
    numpy.ndarray
        The output at ``t``.
    """
    n = A.shape[0]
    dt = t[1] - t[0]
    M = np.vstack([np.hstack([A * dt, B * dt]), np.zeros((1, n + 1))])
    expMT = linalg.expm(M.T)
    Ad = np.ascontiguousarray(expMT[:n, :n])
    Bd = np.ascontiguousarray(expMT[n:, :n][0])
    u = np.ones((t.size, 1))
    xout = _zoh_unit_steps(np.asarray(x0, dtype=float), Ad, Bd, int(t.size))
    return np.squeeze(xout @ C.T) + np.squeeze(u @ D.T)
