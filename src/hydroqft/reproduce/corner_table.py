"""The report's controller table: the thesis's G/F and hydroqft's kept G/F side by side
as an engineer reads them (gain, every zero and pole with its frequency and damping),
each corner on a limit of the design's search flagged (:mod:`hydroqft.qft.corners`)."""

from __future__ import annotations

import html
import math
from typing import Any

from hydroqft.qft.corners import Corner, corners, search_limits

__all__ = ["GAIN_UNITS", "controller_rows", "controller_table", "design_limits"]

#: the unit of each mode's controller gain (the prefilter's is 1)
GAIN_UNITS = {"force": "V/N", "position": "V/m"}


def design_limits(entry: Any, rate_hz: float | None) -> tuple[dict, dict]:
    """The search limits of the kept design's problem for ``G`` and ``F``; without a
    design (a controllers file) the Nyquist frequency of the rig's rate only.

    Parameters
    ----------
    entry : QftDesigns
        One mode's designs.
    rate_hz : float or None, Hz
        The rig's sample rate.

    Returns
    -------
    tuple of dict
        ``(limits of G, limits of F)``, rad/s (:func:`hydroqft.qft.corners.search_limits`).
    """
    problem = getattr(getattr(entry, "rig", None), "design", None)
    problem = getattr(problem, "problem", None)
    if problem is not None:
        return search_limits(problem, "G"), search_limits(problem, "F")
    nyq = {} if not rate_hz else {"Nyquist frequency pi f_samp": math.pi * rate_hz}
    return dict(nyq), dict(nyq)


def _corner_cell(cs: list[Corner]) -> str:
    out = []
    for c in cs:
        text = html.escape(c.text())
        out.append(f'<span class="bad">{text}</span>' if c.flags else text)
    return "<br>".join(out) or "none"


def controller_rows(run: Any, mode: str) -> list[tuple[str, Any, dict]]:
    """The four transfer functions of a mode's table with their names and limits.

    Parameters
    ----------
    run : RunSummary
        The run.
    mode : str
        ``"force"`` or ``"position"``.

    Returns
    -------
    list of (str, TransferFunction or None, dict)
        ``(name, tf, limits)`` for the thesis's G, hydroqft's G, the thesis's F and
        hydroqft's F.
    """
    from hydroqft.controllers.library import get

    entry = run.qft.designs[mode]
    coef = run.qft.coefficients[mode]
    rate = getattr(getattr(entry.ours, "verification", entry.ours), "sample_rate", None)
    lim_g, lim_f = design_limits(entry, rate)
    ours = run.qft.controllers.get(mode) or {}
    tg, tf = coef.thesis_names
    return [(f"thesis G {tg}", get(tg), lim_g), ("hydroqft G (kept)", ours.get("G"), lim_g),
            (f"thesis F {tf}", get(tf), lim_f), ("hydroqft F (kept)", ours.get("F"), lim_f)]


def controller_table(run: Any, mode: str) -> str:
    """The HTML table of :func:`controller_rows`: gain, zeros, poles and the limits
    checked.

    Parameters
    ----------
    run : RunSummary
        The run.
    mode : str
        ``"force"`` or ``"position"``.

    Returns
    -------
    str
        A note and the table (a flagged corner in red, with the limit it sits on).
    """
    rows = []
    for name, tf, lim in controller_rows(run, mode):
        unit = GAIN_UNITS.get(mode, "") if " G" in name else "(dimensionless)"
        if tf is None:
            rows.append(f"<tr><td>{html.escape(name)}</td><td>&ndash;</td><td>not designed"
                        "</td><td></td><td></td></tr>")
            continue
        gain, poles, zeros = corners(tf, lim)
        checked = ", ".join(f"{k} {v:.6g}" for k, v in lim.items()) or "none"
        rows.append(f"<tr><td>{html.escape(name)}</td><td class=\"num\">{gain:.6g} "
                    f"{html.escape(unit)}</td><td>{_corner_cell(zeros)}</td>"
                    f"<td>{_corner_cell(poles)}</td><td>{html.escape(checked)}</td></tr>")
    return ('<p class="note">Controllers as the thesis writes them (gain of the normalized '
            "form: every zero and pole s/w + 1, a pair s^2/w^2 + 2 zeta s/w + 1), frequency "
            "in rad/s and damping zeta; a corner within 0.1 % of a limit of the design's "
            "search (the corner range's floor, the realizable band corner_fraction x the "
            "Nyquist frequency, the Nyquist frequency pi f_samp) is flagged in red: there the "
            "limit, not the specs, placed it.</p>"
            '<table class="controllers"><tr><th>controller</th><th>gain</th><th>zeros</th>'
            "<th>poles</th><th>limits checked [rad/s]</th></tr>" + "".join(rows) + "</table>")
