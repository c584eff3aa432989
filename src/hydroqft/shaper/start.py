"""The loop shaper's starting controller for a design file without one.

A quick search over a few low-order controllers, each scaled over a gain grid, for one
that keeps every closed loop of the family stable (:func:`starting_controller`):

1. the design's own structure (its integrators, zeros and poles at the decade edges of
   the mean design frequency), with ``|L0| = 1`` there;
2. an integrator ``k/s``;
3. a PI ``k (s/w_z + 1)/s`` with ``w_z`` the lowest design frequency;
4. a gain ``k``.

Each is scaled down from ``|L0(w_ref)| = 1`` (``w_ref`` the geometric mean design
frequency) in :data:`GAIN_STEP_DB` steps to :data:`LOWEST_DB`; the first gain that
keeps every plant stable is taken :data:`SPARE_DB` lower when that is stable too (room
to drag).  Without any, the candidate that keeps the most plants stable is taken and the
note says so.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hydroqft.lti.transfer import TransferFunction

__all__ = ["GAIN_STEP_DB", "LOWEST_DB", "SPARE_DB", "starting_controller", "structure_start"]

#: step of the gain scan, dB
GAIN_STEP_DB = 5.0
#: lowest gain tried, dB below |L0(w_ref)| = 1
LOWEST_DB = -160.0
#: the chosen gain lies this far below the first stabilizing one where that is stable too
SPARE_DB = 6.0


def _candidates(design, structure_start: TransferFunction) -> list[tuple[str, TransferFunction]]:
    w = np.asarray(design.omega, dtype=float)
    w_ref = float(np.exp(np.mean(np.log(w[w > 0]))))
    p_ref = abs(complex(design.nominal.freqresp(np.array([w_ref]))[0]))
    wz = float(np.min(w[w > 0]))

    def unit(G: TransferFunction) -> TransferFunction:
        return G * (1.0 / (p_ref * abs(complex(G.freqresp(np.array([w_ref]))[0]))))

    return [("the design's structure", unit(structure_start)),
            ("an integrator", unit(TransferFunction([1.0], [1.0, 0.0]))),
            (f"a PI (zero at {wz:g} rad/s)", unit(TransferFunction([1.0 / wz, 1.0],
                                                                    [1.0, 0.0]))),
            ("a gain", unit(TransferFunction([1.0], [1.0])))]


def starting_controller(design, stability: Callable, structure_start: TransferFunction
                        ) -> tuple[TransferFunction, str]:
    """A controller that keeps every closed loop of the family stable, low in gain.

    Parameters
    ----------
    design : DesignProblem
        The design (its nominal plant and design frequencies).
    stability : callable
        ``stability(G)``: the family's :class:`~hydroqft.qft.checks.FamilyStability`
        with ``G`` (``None`` for measured frequency data).
    structure_start : TransferFunction
        The design's structure with its corners placed (candidate 1).

    Returns
    -------
    G : TransferFunction
        The starting controller.
    note : str
        What was chosen and why (shown on the page).
    """
    n = len(design.family)
    best: tuple[int, str, TransferFunction, float] | None = None
    for what, base in _candidates(design, structure_start):
        for x in np.arange(0.0, LOWEST_DB - 1e-9, -GAIN_STEP_DB):
            G = base * (10.0 ** (x / 20.0))
            st = stability(G)
            if st is None:
                return G, f"start: {what} with |L0| = 1 at the mean design frequency " \
                          "(a measured family: stability not checked)"
            n_bad = len(st.unstable)
            if best is None or n_bad < best[0]:
                best = (n_bad, what, G, x)
            if n_bad == 0:
                lower = base * (10.0 ** ((x - SPARE_DB) / 20.0))
                if x - SPARE_DB >= LOWEST_DB and not stability(lower).unstable:
                    G, x = lower, x - SPARE_DB
                return G, (f"start: {what}, {x:+.0f} dB from |L0| = 1 at the mean design "
                           f"frequency; every one of the {n} closed loops stable")
    assert best is not None
    n_bad, what, G, x = best
    return G, (f"start: no controller of the search keeps every plant stable; {what} at "
               f"{x:+.0f} dB keeps {n - n_bad} of {n} stable")


def structure_start(design) -> TransferFunction:
    """The design's structure with every corner at the mean design frequency's decade
    edges and ``|L0| = 1`` there.

    Parameters
    ----------
    design : DesignProblem
        The design.

    Returns
    -------
    TransferFunction
    """
    st = design.structure
    w = np.asarray(design.omega, dtype=float)
    w_ref = float(np.exp(np.mean(np.log(w[w > 0]))))
    p_ref = abs(complex(design.nominal.freqresp(np.array([w_ref]))[0]))
    x = ([math.log10(w_ref ** st.integrators / p_ref)]
         + [math.log10(w_ref / 10)] * st.real_zeros + [math.log10(w_ref * 10)]
         * st.real_poles + [math.log10(w_ref * 30)] * st.complex_poles
         + [0.7] * st.complex_poles)
    return st.build(np.array(x))
