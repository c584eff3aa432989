"""A controller or prefilter as an engineer reads it: its gain and every pole and zero with
its frequency (rad/s) and damping, each corner that sits on a limit of the design's search
(the corner range's floor or ceiling, ``corner_fraction`` x the upper frequency, the
Nyquist frequency ``pi f_samp`` of a sampled loop) flagged.

A corner on a limit is a corner the search wanted to put further: the structure or the
limit, not the specs, decided it. The report of ``hydroqft reproduce`` and the output of
``hydroqft qft design`` print the same table (:func:`corner_lines`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["AT_LIMIT_RTOL", "Corner", "corner_lines", "corner_report", "corners",
           "search_limits"]

#: a corner within this relative distance of a limit is "at" it
AT_LIMIT_RTOL = 1e-3


@dataclass(frozen=True)
class Corner:
    """One pole or zero (a complex pair counts once).

    Attributes
    ----------
    kind : str
        ``"pole"`` or ``"zero"``.
    frequency : float, rad/s
        ``|s|`` of the root (0 for a root at the origin: an integrator or differentiator).
    damping : float
        ``-Re(s)/|s|``: 1 for a real left-half-plane root, -1 for a real right-half-plane
        one, between for a complex pair; ``nan`` at the origin.
    pair : bool
        A complex-conjugate pair.
    flags : tuple of str
        The limits the corner sits on (or passes), in words with their value in rad/s.
    """

    kind: str
    frequency: float
    damping: float
    pair: bool
    flags: tuple[str, ...] = ()

    def text(self) -> str:
        """The corner in words, e.g. ``"pole 314.159 rad/s, real [AT ...]"``.

        Returns
        -------
        str
        """
        if self.frequency == 0.0:
            what = "integrator" if self.kind == "pole" else "differentiator"
            return f"{self.kind} at 0 ({what})"
        shape = (f"pair, damping {self.damping:.3f}" if self.pair else
                 "real" if self.damping > 0 else "real, right half plane")
        flag = "" if not self.flags else " [" + "; ".join(self.flags) + "]"
        return f"{self.kind} {self.frequency:.6g} rad/s, {shape}{flag}"

    def to_json(self) -> dict[str, Any]:
        """The corner as JSON-ready data.

        Returns
        -------
        dict
            ``{kind, frequency (rad/s), damping, pair, flags}`` (damping ``None`` at the
            origin).
        """
        d = None if math.isnan(self.damping) else float(self.damping)
        return {"kind": self.kind, "frequency": float(self.frequency), "damping": d,
                "pair": self.pair, "flags": list(self.flags)}


def _roots(values: Any, kind: str, limits: Mapping[str, float], scale: float
           ) -> list[Corner]:
    out = []
    for r in np.asarray(values, dtype=complex):
        if r.imag < -1e-9 * max(1.0, abs(r)):
            continue                                   # the pair's lower half
        w = float(abs(r))
        if w <= 1e-9 * scale:
            out.append(Corner(kind, 0.0, float("nan"), False))
            continue
        pair = abs(r.imag) > 1e-9 * w
        out.append(Corner(kind, w, float(-r.real / w), pair, _flags(w, limits)))
    return sorted(out, key=lambda c: c.frequency)


def _flags(w: float, limits: Mapping[str, float]) -> tuple[str, ...]:
    flags = []
    for name, lim in limits.items():
        if lim is None or not np.isfinite(lim) or lim <= 0:
            continue
        if abs(w / lim - 1.0) <= AT_LIMIT_RTOL:
            flags.append(f"AT {name} ({lim:.6g} rad/s)")
        elif name.startswith("Nyquist") and w > lim:
            flags.append(f"above the {name} ({lim:.6g} rad/s)")
    return tuple(flags)


def corners(tf: Any, limits: Mapping[str, float] | None = None
            ) -> tuple[float, list[Corner], list[Corner]]:
    """The gain of the thesis's normalized form, the poles and the zeros of ``tf``.

    Parameters
    ----------
    tf : TransferFunction
        A continuous controller or prefilter.
    limits : mapping of str to float (rad/s), optional
        Named limits of the search (:func:`search_limits`); a corner within
        :data:`AT_LIMIT_RTOL` of one is flagged, one above a ``"Nyquist ..."`` limit too.

    Returns
    -------
    gain : float
        The gain of the normalized form (the controller's units).
    poles, zeros : list of Corner
        Sorted by frequency, origin first.
    """
    lim = dict(limits or {})
    p, z = np.asarray(tf.poles()), np.asarray(tf.zeros())
    scale = float(np.max(np.abs(np.concatenate([p, z, [1.0]]))))
    gain = float(tf.to_normalized().gain)
    return gain, _roots(p, "pole", lim, scale), _roots(z, "zero", lim, scale)


def search_limits(problem: Any, which: str = "G") -> dict[str, float]:
    """The limits the design search of ``problem`` puts on the corners of ``G`` or ``F``.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (its controller structure, design frequencies, sample rate).
    which : {"G", "F"}
        The controller or the prefilter (whose corners a sampled design holds under the
        same ceiling as the controller's).

    Returns
    -------
    dict of str to float, rad/s
        ``{"corner-range floor": ..., "realizable band (corner_fraction x Nyquist
        frequency)" (a sampled design; a continuous one's "corner limit (corner_fraction x
        upper frequency)") or "corner-range ceiling": ..., "Nyquist frequency pi f_samp":
        ...}``, each where it applies (the floor and ceiling for ``G`` only; the Nyquist
        frequency for a sampled design only).
    """
    from hydroqft.qft.sampled_loop import realizable_band

    st = problem.structure
    lo, hi = (float(v) for v in st.corner_range)
    out: dict[str, float] = {}
    if which == "G":
        out["corner-range floor"] = lo
    if getattr(problem, "sample_rate", None):
        top = realizable_band(problem)
        name = "realizable band (corner_fraction x Nyquist frequency)"
    else:
        try:
            top = st.corner_limits(problem.omega)[1]
        except Exception:        # an empty range: the design refuses it itself  # noqa: BLE001
            top = hi
        name = "corner limit (corner_fraction x upper frequency)"
    if top < hi * (1.0 - AT_LIMIT_RTOL):
        out[name] = float(top)
    elif which == "G":
        out["corner-range ceiling"] = hi
    if getattr(problem, "sample_rate", None):
        out["Nyquist frequency pi f_samp"] = float(np.pi * problem.sample_rate)
    return out


def corner_lines(name: str, tf: Any, limits: Mapping[str, float] | None = None,
                 unit: str = "") -> list[str]:
    """The gain and every pole and zero of ``tf``, one line each (``qft design``'s output).

    Parameters
    ----------
    name : str
        What ``tf`` is (e.g. ``"hydroqft G"``).
    tf : TransferFunction or None
        The controller or prefilter (``None``: one line saying so).
    limits : mapping of str to float (rad/s), optional
        :func:`search_limits` of the design (corners on one are flagged).
    unit : str, optional
        The gain's unit.

    Returns
    -------
    list of str
    """
    if tf is None:
        return [f"  {name}: none"]
    gain, poles, zeros = corners(tf, limits)
    lines = [f"  {name}: gain {gain:.6g}{' ' + unit if unit else ''} (normalized form)"]
    lines += [f"    {c.text()}" for c in zeros + poles]
    return lines


def corner_report(problem: Any, comparison: Any) -> list[str]:
    """``qft design``'s controller lines: the thesis's G/F and the designed G/F, gain and
    every pole and zero, corners on a search limit of ``problem`` flagged.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (its search limits, :func:`search_limits`).
    comparison : object
        With ``hydroqft`` (the :class:`~hydroqft.qft.result.DesignResult`) and ``thesis``
        (the thesis pair's verification or ``None``), as
        :func:`hydroqft.studies.design_report.compare` returns.

    Returns
    -------
    list of str
        A heading line, then :func:`corner_lines` of each controller and prefilter.
    """
    lim_g, lim_f = search_limits(problem, "G"), search_limits(problem, "F")
    out = ["controllers (gain of the normalized form; poles and zeros in rad/s, damping; "
           "[AT ...]: a corner on a limit of the search):"]
    th = getattr(comparison, "thesis", None)
    ours = comparison.hydroqft
    if th is not None:
        out += corner_lines("thesis G", th.controller, lim_g)
        out += corner_lines("thesis F", th.prefilter, lim_f)
    out += corner_lines("hydroqft G", ours.controller, lim_g)
    out += corner_lines("hydroqft F", ours.prefilter, lim_f)
    return out
