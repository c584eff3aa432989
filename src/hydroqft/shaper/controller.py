"""Editable controllers and prefilters of the loop shaper: gain, integrators and factors.

A controller is the thesis normalized form written as a list of *elements*, each
one factor of unit DC gain, so that editing one element never moves the others::

    G(s) = gain / s^integrators * prod(element_i(s))

Element kinds (frequencies in rad/s, damping ratios dimensionless):

``zero`` ``{w}``: ``s/w + 1``; ``pole`` ``{w}``: ``1/(s/w + 1)``;
``czero`` / ``cpole`` ``{wn, zeta}``: ``s^2/wn^2 + 2 zeta s/wn + 1`` (or its inverse);
``leadlag`` ``{wz, wp}``: ``(s/wz + 1)/(s/wp + 1)``;
``notch`` ``{wn, zeta_z, zeta_p}``: ``(s^2/wn^2 + 2 zeta_z s/wn + 1) /
(s^2/wn^2 + 2 zeta_p s/wn + 1)``.

``integrators`` may be negative (differentiators).  A controller may also carry a pure
delay ``delay`` (s, ``e^{-s delay}``, the lpshape "delay" element; the prefilter has
none): :meth:`EditableController.tf` is the rational part, :meth:`EditableController.freqresp`
the exact response with the delay, and :mod:`hydroqft.shaper.delay` the rational models
the verification and the rig use for it.  The same JSON travels between the page and
the server (:func:`controller_from_json`, :meth:`EditableController.to_json`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hydroqft.budget import limit
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized

__all__ = ["ELEMENT_KINDS", "EditableController", "controller_from_json", "controller_from_tf"]

#: element kind -> its parameters (frequencies rad/s, damping ratios -)
ELEMENT_KINDS: dict[str, tuple[str, ...]] = {
    "zero": ("w",), "pole": ("w",), "czero": ("wn", "zeta"), "cpole": ("wn", "zeta"),
    "leadlag": ("wz", "wp"), "notch": ("wn", "zeta_z", "zeta_p"),
}
#: most elements one controller may have (a guard against runaway requests)
MAX_ELEMENTS = 40
#: most integrators (or differentiators)
MAX_INTEGRATORS = 4
#: longest delay element, s (the design file's ``[loop] delay`` limit)
MAX_DELAY = float(limit("[loop] delay").high)


@dataclass(frozen=True)
class EditableController:
    """A controller (or prefilter) in element form.

    Parameters
    ----------
    gain : float
        Gain of the normalized form (the unit of ``G`` times
        (rad/s)^integrators, e.g. V/N rad/s).
    integrators : int
        Poles at ``s = 0`` (negative: zeros at ``s = 0``).
    elements : tuple of dict
        The factors (see the module docstring), each ``{"kind": ..., params...}``.
    delay : float, s
        Pure delay ``e^{-s delay}`` in series (``>= 0``; 0: none).
    """

    gain: float
    integrators: int = 0
    elements: tuple = ()
    delay: float = 0.0

    def factors(self) -> dict:
        """Keyword arguments of :func:`hydroqft.lti.transfer.normalized`.

        Returns
        -------
        dict
            ``gain``, ``integrators``, ``differentiators``, ``zeros``, ``poles`` (rad/s),
            ``complex_zeros``, ``complex_poles`` (``(wn rad/s, zeta)`` pairs).
        """
        zeros, poles, cz, cp = [], [], [], []
        for e in self.elements:
            k = e["kind"]
            if k == "zero":
                zeros.append(e["w"])
            elif k == "pole":
                poles.append(e["w"])
            elif k == "czero":
                cz.append((e["wn"], e["zeta"]))
            elif k == "cpole":
                cp.append((e["wn"], e["zeta"]))
            elif k == "leadlag":
                zeros.append(e["wz"])
                poles.append(e["wp"])
            else:
                cz.append((e["wn"], e["zeta_z"]))
                cp.append((e["wn"], e["zeta_p"]))
        return {"gain": self.gain, "integrators": max(self.integrators, 0),
                "differentiators": max(-self.integrators, 0), "zeros": tuple(zeros),
                "poles": tuple(poles), "complex_zeros": tuple(cz), "complex_poles": tuple(cp)}

    def tf(self) -> TransferFunction:
        """The rational part (expanded by :func:`hydroqft.lti.transfer.normalized`),
        without the delay.

        Returns
        -------
        TransferFunction
            ``num(s)/den(s)`` in descending powers of ``s``.
        """
        return normalized(**self.factors())

    def freqresp(self, omega) -> np.ndarray:
        """The exact frequency response, delay included: ``tf()(j w) e^{-j w delay}``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies.

        Returns
        -------
        numpy.ndarray
            Complex response (the unit of ``G``).
        """
        w = np.asarray(omega, dtype=float)
        return self.tf().freqresp(w) * np.exp(-1j * w * self.delay)

    def to_json(self) -> dict:
        """The controller as the JSON the page edits.

        Returns
        -------
        dict
            ``{gain, integrators, elements}`` and ``delay`` (s) where it is not 0.
        """
        out = {"gain": self.gain, "integrators": self.integrators,
               "elements": [dict(e) for e in self.elements]}
        if self.delay:
            out["delay"] = self.delay
        return out

    def structure_counts(self) -> dict:
        """Numbers of free factors by the loop shaper's names.

        Returns
        -------
        dict
            ``integrators``, ``real_zeros``, ``real_poles``, ``complex_poles`` and
            ``other`` (complex zeros and notches, which the automatic shaper cannot
            tune).
        """
        f = self.factors()
        return {"integrators": self.integrators, "real_zeros": len(f["zeros"]),
                "real_poles": len(f["poles"]), "complex_poles": len(f["complex_poles"]),
                "other": len(f["complex_zeros"])}


def _number(v, what: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise HydroqftError(f"{what} must be a number, got {type(v).__name__}")
    x = float(v)
    if not math.isfinite(x) or (positive and x <= 0):
        raise HydroqftError(f"{what} must be a finite number{' > 0' if positive else ''}, "
                            f"got {v!r}")
    return x


def controller_from_json(data, *, allow_delay: bool = True) -> EditableController:
    """Validate the page's controller JSON.

    Parameters
    ----------
    data : mapping
        ``{gain, integrators, elements}`` and optionally ``delay`` (s; see the module
        docstring).
    allow_delay : bool
        Whether a ``delay`` is accepted (the prefilter has none).

    Returns
    -------
    EditableController

    Raises
    ------
    HydroqftError
        A missing or malformed value (one line naming it).
    """
    if not isinstance(data, Mapping):
        raise HydroqftError("controller must be an object {gain, integrators, elements}")
    keys = {"gain", "integrators", "elements"} | ({"delay"} if allow_delay else set())
    unknown = set(data) - keys
    if unknown:
        raise HydroqftError(f"controller: unknown key {sorted(unknown)[0]!r}; use "
                            f"{', '.join(sorted(keys))}")
    delay = _number(data.get("delay", 0.0), "delay (s)")
    if not 0.0 <= delay <= MAX_DELAY:
        raise HydroqftError(f"delay must be in [0, {MAX_DELAY:g}] s, got {delay!r} s")
    gain = _number(data.get("gain"), "controller gain")
    if gain == 0:
        raise HydroqftError("controller gain must not be 0")
    n = data.get("integrators", 0)
    if isinstance(n, bool) or not isinstance(n, int) or abs(n) > MAX_INTEGRATORS:
        raise HydroqftError(f"integrators must be an integer in [-{MAX_INTEGRATORS}, "
                            f"{MAX_INTEGRATORS}]")
    elems = data.get("elements", [])
    if not isinstance(elems, list) or len(elems) > MAX_ELEMENTS:
        raise HydroqftError(f"elements must be a list of at most {MAX_ELEMENTS} factors")
    out = []
    for i, e in enumerate(elems):
        if not isinstance(e, Mapping) or e.get("kind") not in ELEMENT_KINDS:
            raise HydroqftError(f"element {i}: kind must be one of {', '.join(ELEMENT_KINDS)}")
        names = ELEMENT_KINDS[e["kind"]]
        extra = set(e) - {"kind", *names}
        if extra:
            raise HydroqftError(f"element {i} ({e['kind']}): unknown key "
                                f"{sorted(extra)[0]!r}; give {', '.join(names)}")
        item = {"kind": e["kind"]}
        for name in names:
            what = f"element {i} ({e['kind']}) {name}"
            item[name] = _number(e.get(name), what, positive=name == "wn")
            if name.startswith("zeta") and item[name] <= -1.0:
                raise HydroqftError(f"{what} must be > -1")
            if name in ("w", "wz", "wp") and item[name] == 0:
                raise HydroqftError(f"{what} must not be 0 (negative: a right-half-plane "
                                    "root; use integrators for s = 0)")
        out.append(item)
    return EditableController(gain, int(n), tuple(out), delay)


def controller_from_tf(tf: TransferFunction) -> EditableController:
    """Element form of a transfer function (its thesis normalized form).

    Real corners become ``zero``/``pole`` elements (a right-half-plane root keeps
    its negative corner), complex pairs ``czero``/``cpole``.

    Parameters
    ----------
    tf : TransferFunction
        E.g. a thesis controller from :mod:`hydroqft.controllers.library`.

    Returns
    -------
    EditableController
    """
    nf = tf.to_normalized()
    elems = ([{"kind": "zero", "w": _tidy(z)} for z in nf.zeros]
             + [{"kind": "pole", "w": _tidy(p)} for p in nf.poles]
             + [{"kind": "czero", "wn": _tidy(w), "zeta": _tidy(z)} for w, z in nf.complex_zeros]
             + [{"kind": "cpole", "wn": _tidy(w), "zeta": _tidy(z)} for w, z in nf.complex_poles])
    return EditableController(_tidy(nf.gain), int(nf.integrators - nf.differentiators),
                              tuple(elems))


def _tidy(x: float) -> float:
    """``x`` to 12 significant digits (root-finding noise such as 185.00000000000003)."""
    return float(f"{float(x):.12g}")


def unit_controller() -> EditableController:
    """``F = 1``.

    Returns
    -------
    EditableController
    """
    return EditableController(1.0, 0, ())

