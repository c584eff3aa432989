"""Result of :func:`hydroqft.ident.calibration.calibrate`: estimates, intervals, fits, writers.

:class:`CalibrationResult` holds what the calibration found; :meth:`CalibrationResult.write`
puts a rig TOML (read by :meth:`hydroqft.ActuatorParameters.from_toml`), an uncertainty
box TOML (read by :func:`hydroqft.params.uncertainty.load_box`), a JSON summary and the
figure into a folder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft._display import fmt, html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.params.actuator import ActuatorParameters, field_by_key

__all__ = ["CalibrationResult", "ParameterProfile", "RecordFit"]


@dataclass(frozen=True, eq=False)
class RecordFit:
    """Measured and fitted outputs of one record.

    Parameters
    ----------
    name : str
        Record name.
    t : ndarray, s
        Sample times.
    measured, fitted : mapping of str to ndarray, SI unit of each channel
        Per output channel (:data:`hydroqft.ident.calibration_logs.CHANNELS`).
    fit_percent : mapping of str to float, %
        Per channel ``100 (1 - ||y - y_fit|| / ||y - mean(y)||)``.
    chi2_per_sample : float, optional, -
        The record's share of the cost over its residual count (about 1 when the model
        fits to within the noise scale).
    substeps : int, optional
        Fixed RK4 steps per sample of the record's simulations (0: not recorded).
    step_error : float, optional, -
        Their step-doubling difference in units of the noise scale.
    used : bool, optional
        Whether the fit used the record (False: left out, not fitted to its noise level
        by the fit of all records; its outputs are simulated at the estimate).
    leverage : mapping of str to float, optional, -
        Per fitted parameter, its standard error without this record over with it
        (:func:`~hydroqft.ident.calibration.uncertainty.record_leverage`): 1 where the
        record adds nothing, inf where only it determines the parameter, NaN where the
        parameter is undetermined either way; empty for a record the fit left out.
    """

    name: str
    t: np.ndarray
    measured: Mapping[str, np.ndarray]
    fitted: Mapping[str, np.ndarray]
    fit_percent: Mapping[str, float]
    chi2_per_sample: float = math.nan
    substeps: int = 0
    step_error: float = math.nan
    used: bool = True
    leverage: Mapping[str, float] = field(default_factory=dict)

    @property
    def mean_fit_percent(self) -> float:
        """Mean of the channels' fit, %."""
        return float(np.mean(list(self.fit_percent.values())))


@dataclass(frozen=True, eq=False)
class ParameterProfile:
    """Profile likelihood of one parameter: the cost with the others re-optimized.

    Parameters
    ----------
    symbol : str
        The parameter (thesis symbol).
    values : ndarray, SI unit of the parameter
        Grid of the profile, increasing (the estimate included).
    cost_increase : ndarray, -
        Delta J at each grid value (minimum over the other parameters, minus the fit's
        cost; clipped at 0).
    threshold : float, -
        The 95 % threshold on Delta J (t^2 kappa s^2 + roughness, as the Jacobian region).
    interval : tuple of float or None, SI unit of the parameter
        Where the profile crosses the threshold on both sides; None unless determined.
    lower, upper : float or None, SI unit of the parameter
        The crossing on each side (None: open on that side within the range profiled).
    verdict : {"determined", "one-sided", "flat"}
        Both sides cross, one does, none does (the data do not determine it).
    lower_cost : tuple of float or None
        ``(Delta J, value)`` of a point with a cost below the fit's (a local minimum
        was found), else None.
    """

    symbol: str
    values: np.ndarray
    cost_increase: np.ndarray
    threshold: float
    interval: tuple[float, float] | None
    lower: float | None
    upper: float | None
    verdict: str
    lower_cost: tuple[float, float] | None = None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (SI).

        Returns
        -------
        dict
            Grid, Delta J, threshold, interval, one-sided crossings and verdict.
        """
        return {"values": [float(v) for v in self.values],
                "cost_increase": [float(v) for v in self.cost_increase],
                "threshold": self.threshold,
                "interval_95": list(self.interval) if self.interval else None,
                "lower": self.lower, "upper": self.upper, "verdict": self.verdict,
                "lower_cost": list(self.lower_cost) if self.lower_cost else None}


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Parameters
    ----------
    params : ActuatorParameters
        The calibrated rig (start parameters with the estimates).
    start : ActuatorParameters
        The start parameters.
    symbols : tuple of str
        Fitted parameters (thesis symbols), in column order.
    estimates : mapping of str to float, SI unit of each parameter
        Estimates.
    intervals : mapping of str to tuple of float or None, SI unit of each parameter
        95 % confidence intervals (Jacobian, or the profile's where only the profile
        determines the parameter: :attr:`interval_sources`); None for a parameter that
        is not identifiable.
    std_errors : mapping of str to float or None, SI unit of each parameter
        Linearized standard errors (None where not identifiable).
    identifiable : mapping of str to bool
        The identifiability verdict per parameter.
    correlation : ndarray, shape (p, p), -
        Correlation matrix of the estimates (NaN rows for undetermined ones).
    singular_values : ndarray, -
        Singular values of the scaled Jacobian.
    condition_number : float, -
        Largest over smallest singular value.
    rank : int
        Numerical rank of the scaled Jacobian.
    bounds : mapping of str to tuple of float, SI unit of each parameter
        The fit's bounds.
    records : tuple of RecordFit
        Per-record measured vs fitted outputs.
    cost : float, -
        Final weighted output error J (sum of squared scaled residuals).
    n_residuals : int
        Number of residuals N.
    evaluations : int
        Model evaluations (records x residual calls, Jacobians included).
    starts : int
        Starting points tried.
    wall_time : float, s
        Wall-clock time of the fit.
    variance_inflation : float, -
        Factor on the covariance for serially correlated residuals (AR(1), >= 1).
    roughness : float, -
        Largest departure of the output error from its Gauss-Newton model within the
        95 % region (each coordinate within the derivative step); added to the 95 %
        threshold of Delta J.
    bootstrap_intervals : mapping of str to tuple of float, optional, SI unit of each
        parameter
        95 % intervals of the moving-block residual bootstrap over segments (one-step
        refits; estimate +- t x their standard deviation with the roughness term, scaled
        coordinates); None when no bootstrap was run.
    bootstrap_draws : int
        Number of bootstrap refits (0: none).
    notes : tuple of str
        Warnings about the fit (rank deficiency, estimates at a bound, roughness).
    scaled_std_errors : mapping of str to float, -
        Standard error of every parameter in the scaled coordinates (z in [0, 1] across
        its range), identifiable or not.
    verdicts : mapping of str to str
        ``"identifiable"`` or why not (singular direction, standard error, profile).
    interval_sources : mapping of str to str
        ``"jacobian"`` or ``"profile"`` per parameter with an interval.
    profiles : mapping of str to ParameterProfile
        Profile likelihoods computed (``profile=``).
    threshold : float, -
        The 95 % threshold on the cost increase Delta J.
    roughness_by_record : mapping of str to float, -
        The roughness of each record's share of the output error.
    bootstrap_variance_ratio : mapping of str to float, -
        Per parameter, the variance of the bootstrap's one-step refits over the
        Jacobian's noise variance (kappa s^2 (J^T J)^-1, AR(1)): above 1 the block
        resampling sees more correlated error than the AR(1) factor (empty without
        bootstrap).
    """

    params: ActuatorParameters
    start: ActuatorParameters
    symbols: tuple[str, ...]
    estimates: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float] | None]
    std_errors: Mapping[str, float | None]
    identifiable: Mapping[str, bool]
    correlation: np.ndarray
    singular_values: np.ndarray
    condition_number: float
    rank: int
    bounds: Mapping[str, tuple[float, float]]
    records: tuple[RecordFit, ...]
    cost: float
    n_residuals: int
    evaluations: int
    starts: int
    wall_time: float
    variance_inflation: float = 1.0
    roughness: float = 0.0
    bootstrap_intervals: Mapping[str, tuple[float, float]] | None = None
    bootstrap_draws: int = 0
    notes: tuple[str, ...] = field(default=())
    scaled_std_errors: Mapping[str, float] = field(default_factory=dict)
    verdicts: Mapping[str, str] = field(default_factory=dict)
    interval_sources: Mapping[str, str] = field(default_factory=dict)
    profiles: Mapping[str, ParameterProfile] = field(default_factory=dict)
    threshold: float = math.nan
    roughness_by_record: Mapping[str, float] = field(default_factory=dict)
    bootstrap_variance_ratio: Mapping[str, float] = field(default_factory=dict)

    @property
    def fit_percent(self) -> dict[str, float]:
        """Mean fit per record, %."""
        return {r.name: r.mean_fit_percent for r in self.records}

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready summary (SI units).

        Returns
        -------
        dict
            Parameters with estimate, interval, standard error, bounds, unit and
            identifiability; correlation; rank and condition number; fit per record.
        """
        rows = {}
        for s in self.symbols:
            f = field_by_key(s)
            iv = self.intervals[s]
            rows[s] = {"estimate": self.estimates[s], "unit": f.metadata["unit"],
                       "start": float(getattr(self.start, f.name)),
                       "interval_95": list(iv) if iv is not None else None,
                       "std_error": self.std_errors[s],
                       "identifiable": self.identifiable[s],
                       "bounds": list(self.bounds[s]),
                       "bootstrap_95": (list(self.bootstrap_intervals[s])
                                        if self.bootstrap_intervals
                                        and s in self.bootstrap_intervals else None),
                       "verdict": self.verdicts.get(s),
                       "interval_source": self.interval_sources.get(s),
                       "scaled_std_error": self.scaled_std_errors.get(s),
                       "profile": (self.profiles[s].to_json() if s in self.profiles
                                   else None)}
        corr = [[None if not math.isfinite(v) else float(v) for v in row]
                for row in self.correlation]
        return {"parameters": rows, "correlation": {"symbols": list(self.symbols),
                                                    "matrix": corr},
                "rank": self.rank, "condition_number": self.condition_number,
                "singular_values": [float(v) for v in self.singular_values],
                "fit_percent": {r.name: dict(r.fit_percent) for r in self.records},
                "records": {r.name: {"chi2_per_sample": r.chi2_per_sample,
                                     "substeps": r.substeps,
                                     "step_error_sigma": r.step_error, "used": r.used,
                                     "leverage": dict(r.leverage)}
                            for r in self.records},
                "cost": self.cost, "n_residuals": self.n_residuals,
                "evaluations": self.evaluations, "starts": self.starts,
                "variance_inflation": self.variance_inflation, "roughness": self.roughness,
                "roughness_by_record": dict(self.roughness_by_record),
                "bootstrap_variance_ratio": dict(self.bootstrap_variance_ratio),
                "bootstrap_draws": self.bootstrap_draws, "threshold_95": self.threshold,
                "wall_time_s": self.wall_time, "notes": list(self.notes)}

    def to_pandas(self) -> Any:
        """One row per fitted parameter.

        Returns
        -------
        pandas.DataFrame
            Columns ``estimate``, ``low_95``, ``high_95``, ``std_error``,
            ``identifiable``, ``unit``, ``start``, ``bound_low``, ``bound_high``,
            ``boot_low_95``, ``boot_high_95`` (NaN without bootstrap), ``profile``
            (the profile's verdict, empty when none), ``profile_low_95``,
            ``profile_high_95`` (NaN where open or none), ``verdict``, SI, indexed by
            symbol.
        """
        import pandas as pd

        data = []
        boot = self.bootstrap_intervals or {}
        for s in self.symbols:
            iv = self.intervals[s]
            data.append({"symbol": s, "estimate": self.estimates[s],
                         "low_95": iv[0] if iv else math.nan,
                         "high_95": iv[1] if iv else math.nan,
                         "std_error": self.std_errors[s] if self.std_errors[s] is not None
                         else math.nan,
                         "identifiable": self.identifiable[s],
                         "unit": field_by_key(s).metadata["unit"],
                         "start": float(getattr(self.start, field_by_key(s).name)),
                         "bound_low": self.bounds[s][0], "bound_high": self.bounds[s][1],
                         "boot_low_95": boot.get(s, (math.nan, math.nan))[0],
                         "boot_high_95": boot.get(s, (math.nan, math.nan))[1],
                         "profile": self.profiles[s].verdict if s in self.profiles else "",
                         "profile_low_95": _or_nan(self.profiles.get(s), "lower"),
                         "profile_high_95": _or_nan(self.profiles.get(s), "upper"),
                         "verdict": self.verdicts.get(s, "")})
        return pd.DataFrame(data).set_index("symbol")

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Measured vs fitted outputs and residuals per record, then the profiles.

        Parameters
        ----------
        ax : sequence of matplotlib.axes.Axes, optional
            Two axes per row (fit and residual of each record and channel, then the
            profiles two per row), row by row (default: a new figure).
        **kwargs
            Passed to :func:`hydroqft.plotting.calibration.plot_calibration`
            (``max_records``, ``figure``).

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from hydroqft.plotting.calibration import plot_calibration

        return plot_calibration(self, ax=ax, **kwargs)

    def __repr__(self) -> str:
        n_id = sum(bool(v) for v in self.identifiable.values())
        items: list[tuple[str, Any]] = []
        for sym in self.symbols:
            iv = self.intervals.get(sym)
            unit = field_by_key(sym).metadata["unit"]
            items.append((sym, f"{fmt(self.estimates[sym])} {unit}" + (
                f" [{fmt(iv[0])}, {fmt(iv[1])}]" if iv else " (not identifiable)")))
        items += [("fit", ", ".join(f"{k} {fmt(v)} %" for k, v in self.fit_percent.items())),
                  ("cost", self.cost), ("rank", self.rank),
                  ("condition_number", self.condition_number)]
        return short_repr(type(self).__name__, f"{len(self.symbols)} parameters, {n_id} "
                          f"identifiable, {len(self.records)} records", items)

    def _repr_html_(self) -> str:
        return html_table(self)

    def rig_toml(self, *, sources: Sequence[str] = ()) -> str:
        """The calibrated rig as a parameter TOML (``ActuatorParameters.from_toml`` reads it).

        Every parameter is written (SI), the fitted ones with their provenance.

        Parameters
        ----------
        sources : sequence of str, optional
            Log files to name in the provenance.

        Returns
        -------
        str
            The TOML text.
        """
        names = ", ".join(sources) if sources else ", ".join(r.name for r in self.records)
        lines = ["# Rig calibrated by `hydroqft calibrate` (hydroqft.ident.calibrate).",
                 f"# Records: {names}.",
                 f"# Fitted: {', '.join(self.symbols)}; weighted output error {self.cost:.6g} "
                 f"over {self.n_residuals} residuals; Jacobian rank {self.rank} of "
                 f"{len(self.symbols)}, condition number {self.condition_number:.3g}.",
                 "# The other values are the start configuration's.", "", "[parameters]"]
        for f in fields(ActuatorParameters):
            sym = f.metadata["symbol"]
            value = float(getattr(self.params, f.name))
            if sym in self.symbols:
                iv = self.intervals[sym]
                start = float(getattr(self.start, f.name))
                why = (f"95 % interval [{iv[0]:.6g}, {iv[1]:.6g}] {f.metadata['unit']}"
                       if iv is not None else "NOT identifiable from these records ("
                       f"{self.verdicts.get(sym, 'undetermined')}): no interval; the start "
                       f"value is kept (the fit wandered to {value:.6g}, undetermined)")
                if iv is None:
                    value = start
                lines.append(f"# {sym}: calibrated from {len(self.records)} record(s); "
                             f"start {start:.6g}; {why}")
                lines.append(f'{_toml_key(sym)} = {{ value = {value!r}, source = "calibrated '
                             f'(hydroqft calibrate)", note = "{why}" }}')
            else:
                lines.append(f"{_toml_key(sym)} = {value!r}")
        return "\n".join(lines) + "\n"

    def box_toml(self) -> str:
        """The 95 % intervals as an uncertainty box TOML (``load_box`` reads it).

        Only identifiable parameters enter the box; the nominal is the estimate.

        Returns
        -------
        str
            The TOML text.

        Raises
        ------
        hydroqft.errors.HydroqftError
            No fitted parameter is identifiable (the box would be empty).
        """
        keep = [s for s in self.symbols if self.intervals[s] is not None]
        if not keep:
            raise HydroqftError("no fitted parameter is identifiable from these records; "
                                "there is no uncertainty box to write (add records that "
                                "excite them, or fit fewer parameters)")
        lines = ["# Uncertainty box from the 95 % intervals of `hydroqft calibrate`.",
                 "[meta]", 'title = "calibrated 95 % intervals"',
                 f'source = "hydroqft calibrate, {len(self.records)} record(s)"', ""]
        for s in keep:
            lo, hi = self.intervals[s]
            f = field_by_key(s)
            lines += [f"[parameters.{_toml_key(s)}]", f"nominal = {self.estimates[s]!r}",
                      f"range = [{lo!r}, {hi!r}]", f'unit = "{f.metadata["unit"]}"',
                      f'source = "calibrated (95 % {self.interval_sources.get(s, "jacobian")} '
                      'interval)"', ""]
        return "\n".join(lines)

    def write(self, out_dir: str | Path, *, sources: Sequence[str] = (),
              plot: bool = True) -> list[str]:
        """Write ``rig.toml``, ``box.toml`` (when any parameter is identifiable),
        ``calibration.json`` and ``calibration.png`` into ``out_dir``.

        Parameters
        ----------
        out_dir : str or os.PathLike
            The folder (created).
        sources : sequence of str, optional
            Log files named in the rig file's provenance.
        plot : bool, optional
            Whether to draw the figure (needs matplotlib).

        Returns
        -------
        list of str
            Files written.
        """
        from hydroqft._io import atomic_write_json, atomic_write_text

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "rig.toml"]
        atomic_write_text(files[0], self.rig_toml(sources=sources))
        if any(v is not None for v in self.intervals.values()):
            files.append(out / "box.toml")
            atomic_write_text(files[-1], self.box_toml())
        files.append(out / "calibration.json")
        atomic_write_json(files[-1], self.to_json())
        if plot:
            from hydroqft.plotting.rig import save_figure

            files.append(save_figure(self.plot(), out / "calibration.png"))
        return [str(f) for f in files]


def _or_nan(prof: ParameterProfile | None, side: str) -> float:
    value = getattr(prof, side) if prof is not None else None
    return math.nan if value is None else float(value)


def _toml_key(symbol: str) -> str:
    return symbol if symbol.replace("_", "").isalnum() else f'"{symbol}"'
