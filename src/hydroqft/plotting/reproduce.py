"""Figures of the reproduce report (matplotlib object API only, PNG bytes)."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["bode_family", "png_bytes", "scenario_overlay"]


def png_bytes(fig: Figure, dpi: int = 80) -> bytes:
    """The figure as PNG bytes, without a timestamp (same figure -> same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def bode_family(tfs: list, title: str, omega: np.ndarray | None = None, *,
                figure: Figure | None = None) -> Figure:
    """Bode magnitude and phase of every transfer function of ``tfs`` (Figs. 4.1, 4.12)."""
    w = np.geomspace(1e-2, 1e3, 300) if omega is None else omega
    fig = figure if figure is not None else Figure(figsize=(6.4, 4.6))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for k, tf in enumerate(tfs):
        h = tf.freqresp(w)
        ax_m.semilogx(w, 20 * np.log10(np.abs(h)), lw=0.6, color="tab:blue", alpha=0.6,
                      gid=f"member:{k}")
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(h))), lw=0.6, color="tab:blue",
                      alpha=0.6)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title(f"{title} ({len(tfs)} models)", fontsize=9)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    return fig


_PANELS = {"force": (("f", "r_f", 1.0, "force [N]"),),
           "position": (("x", "r_x", 1e3, "position [mm]"),),
           "contact": (("f", "r_f", 1.0, "force [N]"), ("x", "r_x", 1e3, "position [mm]"))}


def scenario_overlay(title: str, control: str, variants: dict[str, Any]) -> Figure:
    """Thesis-controller vs hydroqft-controller runs of one scenario, overlaid.

    ``variants``: label -> ScenarioResult (the same runs under each controller pair)."""
    panels = _PANELS.get(control, _PANELS["position"])
    fig = Figure(figsize=(6.8, 2.4 * len(panels) + 0.6))
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    styles = ({"color": "k", "lw": 1.0}, {"color": "tab:red", "lw": 1.0, "ls": "--"})
    colors = ("k", "tab:blue", "tab:green", "tab:purple")
    for ax, (sig, ref, scale, label) in zip(axes, panels, strict=True):
        for (vname, result), style in zip(variants.items(), styles, strict=False):
            for i, (run_label, res) in enumerate(result.results[:4]):
                st = dict(style)
                if len(result.results) > 1 and vname == next(iter(variants)):
                    st["color"] = colors[i % len(colors)]
                ax.plot(res.t, np.asarray(res[sig]) * scale, **st,
                        label=f"{vname}: {run_label}" if len(result.results) > 1 else vname)
            if vname == next(iter(variants)):
                first = result.results[0][1]
                if ref in first.signals:
                    r = np.asarray(first[ref], dtype=float) * scale
                    if np.any(np.isfinite(r)):
                        ax.plot(first.t, r, color="0.5", lw=0.7, ls=":", label="set-point")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=6, frameon=False, ncol=2)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title, fontsize=8)
    fig.tight_layout()
    return fig
