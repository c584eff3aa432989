"""The sampled loop a controller runs in: its sample rate and computation delay.

:func:`check_loop` validates the two numbers a design problem
(:class:`~hydroqft.qft.problem.DesignProblem`) and :mod:`hydroqft.qft.sampled` share:
the rate (Hz; ``None`` for a continuous design) and the delay from the sample to the
held output (s).
"""

from __future__ import annotations

import math

from hydroqft.errors import HydroqftError

__all__ = ["check_loop"]


def check_loop(sample_rate: float | str | None, delay: float = 0.0
               ) -> tuple[float | None, float]:
    """Validate a loop's sample rate and delay.

    Parameters
    ----------
    sample_rate : float or None, Hz
        The rate (pass the rig's: ``params.sample_rate``); ``None`` or 0: continuous.
        ``"rig"`` (deprecated, goes in 0.4) is the *built-in default* actuator's rate.
    delay : float, s
        Computation delay (>= 0; only with a sample rate).

    Returns
    -------
    sample_rate : float or None, Hz
    delay : float, s

    Raises
    ------
    HydroqftError
        A negative or non-finite value, or a delay without a sample rate.
    """
    if isinstance(sample_rate, str):
        if sample_rate != "rig":
            raise HydroqftError(f"sample_rate {sample_rate!r}: give a rate in Hz, 'rig' or "
                                "None (a continuous design)")
        import warnings

        from hydroqft.params.actuator import ActuatorParameters

        warnings.warn("sample_rate='rig' is the built-in default actuator's f_samp, not "
                      "yours; pass your rig's params.sample_rate ('rig' goes in 0.4)",
                      DeprecationWarning, stacklevel=3)
        sample_rate = ActuatorParameters.default().sample_rate
    if sample_rate is not None:
        if isinstance(sample_rate, bool) or not isinstance(sample_rate, int | float):
            raise HydroqftError("sample_rate must be a number of Hz, 'rig' or None")
        sample_rate = float(sample_rate)
        if not (math.isfinite(sample_rate) and sample_rate >= 0):
            raise HydroqftError(f"sample_rate {sample_rate!r} Hz must be finite and >= 0 "
                                "(0: a continuous design)")
        sample_rate = sample_rate or None
    if isinstance(delay, bool) or not isinstance(delay, int | float):
        raise HydroqftError("delay must be a number of seconds")
    delay = float(delay)
    if not (math.isfinite(delay) and delay >= 0):
        raise HydroqftError(f"delay {delay!r} s must be finite and >= 0")
    if delay > 0 and sample_rate is None:
        raise HydroqftError("a computation delay needs a sampled loop; give [loop] "
                            "sample_rate or set delay = 0")
    return sample_rate, delay
