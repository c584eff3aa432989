"""The thesis's controllers, prefilters and tracking bounds, shipped by name.

Units: force controllers map a force error in N to valve volts (V/N);
position controllers map a position error in m to volts (V/m).
"""

from __future__ import annotations

from dataclasses import dataclass

from hydroqft.errors import ScenarioError
from hydroqft.lti import TransferFunction, normalized


@dataclass(frozen=True)
class NamedTF:
    """A transfer function with the thesis equation it comes from.

    Parameters
    ----------
    name : str
        Library key, e.g. ``"G_4.54"``.
    equation : str
        Thesis equation number, e.g. ``"(4.54)"``.
    description : str
        What it is, with its unit.
    tf : TransferFunction, V/N, V/m or -
        The transfer function: force controllers V/N, position controllers V/m,
        prefilters and tracking models dimensionless.
    """

    name: str
    equation: str
    description: str
    tf: TransferFunction


def _lib() -> dict[str, NamedTF]:
    items = [
        NamedTF("G_4.24", "(4.24)", "force controller, linear QFT design (V/N)",
                normalized(0.052, integrators=1, zeros=(3.8, 39.0), poles=(100.0, 300.0))),
        NamedTF("F_4.25", "(4.25)", "force prefilter, linear QFT design",
                normalized(1.0, poles=(6.5, 6.7))),
        NamedTF("G_4.54", "(4.54)", "force controller, nonlinear QFT design (V/N)",
                normalized(0.04, integrators=1, zeros=(3.8, 38.0),
                           complex_poles=((185.0, 1.0),))),
        NamedTF("F_4.55", "(4.55)", "force prefilter, nonlinear QFT design",
                normalized(1.0, poles=(6.5, 6.7))),
        NamedTF("G_5.20", "(5.20)", "position controller, nonlinear QFT design (V/m)",
                normalized(470.0, integrators=1, zeros=(2.9, 38.0),
                           complex_poles=((60.0, 0.45),))),
        NamedTF("F_5.21", "(5.21)", "position prefilter",
                normalized(1.0, zeros=(65.0,), poles=(3.8, 25.0))),
        NamedTF("Tu_4.22a", "(4.22a)", "upper tracking bound (force and position, (5.17))",
                normalized(1.0, zeros=(2.8,), poles=(4.0, 7.0, 8.0))),
        NamedTF("Tl_4.22b", "(4.22b)", "lower tracking bound (force and position, (5.17))",
                normalized(1.0, poles=(4.8, 80.0),
                           complex_poles=((50.0**0.5, 9.6 / 50.0 * 50.0**0.5 / 2.0),))),
    ]
    return {i.name: i for i in items}


LIBRARY: dict[str, NamedTF] = _lib()

def controller_mode(name: str) -> str | None:
    """``"force"`` or ``"position"`` for a library controller or pair name, else ``None``
    (a prefilter, a tracking bound or an unknown name).

    Parameters
    ----------
    name : str
        A pair (``"force-nonlinear"``) or a library key or equation (``"G_5.20"``, ``"5.20"``).

    Returns
    -------
    str or None
    """
    key = PAIRS[name][0] if name in PAIRS else name
    item = LIBRARY.get(key) or LIBRARY.get(f"G_{key.strip('()')}")
    if item is None:
        return None
    for mode in ("force", "position"):
        if item.description.startswith(f"{mode} controller"):
            return mode
    return None


#: controller + prefilter pairs of the three designs
PAIRS = {
    "force-linear": ("G_4.24", "F_4.25"),
    "force-nonlinear": ("G_4.54", "F_4.55"),
    "position": ("G_5.20", "F_5.21"),
}


def get(name: str) -> TransferFunction:
    """A library transfer function by name (e.g. ``"G_4.54"``) or equation (``"4.54"``).

    Parameters
    ----------
    name : str
        A key of :data:`LIBRARY` or a thesis equation number, with or without
        parentheses.

    Returns
    -------
    TransferFunction, V/N, V/m or -
        The controller (V/N force, V/m position), prefilter or tracking model
        (dimensionless).

    Raises
    ------
    hydroqft.errors.ScenarioError
        Unknown name; the message lists the known ones.
    """
    key = name if name in LIBRARY else next(
        (k for k, v in LIBRARY.items() if v.equation.strip("()") == name.strip("()")), None)
    if key is None:
        raise ScenarioError(f"unknown controller '{name}'; known: {', '.join(LIBRARY)}")
    return LIBRARY[key].tf


def tracking_bounds() -> tuple[TransferFunction, TransferFunction]:
    """(Tu, Tl) of (4.22), also used for the position loop (5.17).

    Returns
    -------
    Tu : TransferFunction, -
        Upper tracking model (4.22a).
    Tl : TransferFunction, -
        Lower tracking model (4.22b).
    """
    return LIBRARY["Tu_4.22a"].tf, LIBRARY["Tl_4.22b"].tf
