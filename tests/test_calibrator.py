"""The calibration as an estimator (hydroqft.ident.calibration.Calibrator) and its steps.

The estimator contract (scikit-learn's): ``__init__`` stores the hyperparameters and
nothing else, ``fit`` validates them (one-line errors naming the setting and the fix,
before any record is read), returns ``self`` with the fitted attributes ending in ``_``,
and refits to the same numbers; :func:`calibrate` is the estimator's one-call form, to
the bit.  The steps on problems with known answers: the scaled box and its intervals
(closed forms), the finite-difference Jacobian and the Levenberg-Marquardt fit of a linear
least-squares problem (``numpy.linalg.lstsq``), the AR(1) inflation of a long AR(1)
series ((1 + rho) / (1 - rho)).  And the numbers of the calibration before it was split
into steps (recorded from the single 287-line function, commit b7ef847).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_calibrate import HIDDEN, NOISY, records

from hydroqft.errors import HydroqftError
from hydroqft.ident import Calibrator, calibrate
from hydroqft.ident.calibration import NotFittedError, parameter_bounds
from hydroqft.ident.calibration.optimize import levenberg_marquardt, multistart
from hydroqft.ident.calibration.problem import jacobian
from hydroqft.ident.calibration.settings import validate_settings
from hydroqft.ident.calibration.space import DIFF_STEP, ParameterScale
from hydroqft.ident.calibration.uncertainty import correlation_inflation, record_leverage


@pytest.fixture(scope="module")
def open_record():
    """One open-loop log (x only, 1.2 s): a fit of tau takes about a second."""
    return records(NOISY.with_overrides(tau=HIDDEN["tau"]), 1)[2:]


SETTINGS = dict(params=NOISY, starts=2, seed=3, bootstrap=20, profile=1)


@pytest.fixture(scope="module")
def fitted_estimator(open_record):
    """``Calibrator(["tau"], **SETTINGS)`` fitted once (at the log's 256 steps per sample,
    conftest; not a convergence test): the first fit of both estimator tests."""
    from conftest import capped_substeps

    cal = Calibrator(["tau"], **SETTINGS)
    with pytest.MonkeyPatch.context() as mp:
        capped_substeps(mp, 256)
        assert cal.fit(open_record) is cal
    return cal


def _same(a, b) -> bool:
    """Exact equality of result fields, NaN equal to NaN, arrays and nested containers."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dataclass_fields__") and type(a) is type(b):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _same_result(a, b) -> list[str]:
    """The fields of two CalibrationResults that differ (wall time aside)."""
    return [f for f in a.__dataclass_fields__
            if f != "wall_time" and not _same(getattr(a, f), getattr(b, f))]


# ------------------------------------------------------------------ the estimator contract
def test_init_only_stores_hyperparameters():
    bad = dict(params="rig.toml", bounds=[1, 2], starts=0, seed=-1, max_nfev=0, workers=0,
               check="yes", bootstrap=1, profile=-1, loop_sensors=None, global_points=-1)
    cal = Calibrator("not a list", **bad)               # nothing is checked here
    assert cal.get_params() == {"fit_parameters": "not a list", **bad}
    for key, value in bad.items():
        assert getattr(cal, key) is value               # stored as given, not copied
    assert not [k for k in vars(cal) if k.endswith("_")]
    with pytest.raises(NotFittedError, match=r"Calibrator\.result_ is not set: call fit"):
        _ = cal.result_
    assert not hasattr(cal, "params_")                  # an AttributeError too
    assert cal.set_params(starts=3, seed=1) is cal and (cal.starts, cal.seed) == (3, 1)
    with pytest.raises(HydroqftError, match="no hyperparameter 'start'; did you mean starts"):
        cal.set_params(start=2)


def test_fit_returns_self_with_fitted_attributes(fitted_estimator):
    cal = fitted_estimator            # fit() returned self (asserted in the fixture)
    res = cal.result_
    assert cal.params_ is res.params
    assert cal.estimates_ == res.estimates and cal.intervals_ == res.intervals
    assert cal.identifiable_ == {"tau": True}
    lo, hi = cal.intervals_["tau"]
    assert lo < cal.estimates_["tau"] < hi and lo <= HIDDEN["tau"] <= hi
    assert cal.params_.valve_time_constant == cal.estimates_["tau"]
    assert res.starts == 2 and res.bootstrap_draws == 20 and set(res.profiles) == {"tau"}
    assert cal.get_params()["starts"] == 2              # the fit leaves them as they were


def test_refit_same_seed_identical_and_wrapper_bit_identical(open_record, fitted_estimator,
                                                             substep_cap):
    """Two fits of one estimator, a fresh estimator from its get_params(), and
    calibrate() give the same numbers to the bit (Sobol' starts, roughness points,
    bootstrap and profile all seeded); every fit capped alike at the log's 256 steps per
    sample (conftest; test_numbers_unchanged_from_the_single_function runs the default)."""
    substep_cap(256)
    cal = fitted_estimator
    first = cal.result_
    second = cal.fit(open_record).result_
    assert second is not first
    assert _same_result(first, second) == []
    clone = Calibrator(**cal.get_params()).fit(open_record).result_
    assert _same_result(first, clone) == []
    wrapped = calibrate(open_record, fit=["tau"], **SETTINGS)
    assert _same_result(first, wrapped) == []
    # the comparison sees a change: another seed moves the Sobol' start and the bootstrap
    other = calibrate(open_record, fit=["tau"], **{**SETTINGS, "seed": 4})
    assert "bootstrap_intervals" in _same_result(first, other)


def test_numbers_unchanged_from_the_single_function(open_record):
    """Pinned numbers of a two-parameter fit with a flat profile, re-recorded in issue 24
    (before: cost 257, 95 % threshold 188): the converged step count (the roughness of the
    unconverged model gone), tau's default range 1-100 ms instead of Table 4.2's
    20-40 ms, the noise scale from the rig's stated sensor noise; re-recorded again when
    the rig located stick-slip events inside the step (cost 249.87 -> 237.64, chi-square
    0.99 per sample, 40 RK4 steps per sample, 149 -> 75 record simulations); the hidden
    tau = 0.034 lies in the interval.  Pinned without the global stage
    (``global_points=0``, the fit before it, bit-identical with the batched Jacobian)."""
    res = Calibrator(["tau", "k_s"], params=NOISY, profile=1, global_points=0
                     ).fit(open_record).result_
    glob = Calibrator(["tau", "k_s"], params=NOISY, profile=1).fit(open_record).result_
    assert res.estimates["tau"] == pytest.approx(0.034016950466009346, rel=1e-9)
    assert res.estimates["k_s"] == pytest.approx(100000000.00000018, rel=1e-9)
    assert res.intervals["tau"] == pytest.approx((0.033989347174801586, 0.03404457617429037),
                                                 rel=1e-9)
    assert res.intervals["tau"][0] <= HIDDEN["tau"] <= res.intervals["tau"][1]
    assert res.intervals["k_s"] is None
    assert res.cost == pytest.approx(237.64226646483965, rel=1e-9)
    assert res.threshold == pytest.approx(6.220225951254814, rel=1e-9)
    assert res.n_residuals == 241 and res.evaluations == 75 and res.rank == 1
    assert res.verdicts["k_s"].startswith("flat profile")
    # the global stage (the default) lands in the same basin: no higher cost, tau inside
    # the pinned interval, k_s flat as before
    assert glob.cost <= res.cost + 1e-9
    assert res.intervals["tau"][0] <= glob.estimates["tau"] <= res.intervals["tau"][1]
    assert glob.intervals["k_s"] is None and glob.verdicts["k_s"].startswith("flat profile")
    assert glob.notes[0].startswith("global stage: 65 points costed on the coarse model")


BAD = [
    (dict(fit_parameters=[]), "at least one parameter to fit"),
    (dict(fit_parameters="tau"), r"parameters to fit = 'tau': give a list .* e\.g\. \['tau'"),
    (dict(fit_parameters=["tau", "valve_time_constant"]), "tau is listed twice"),
    (dict(fit_parameters=["tua"]), r"unknown parameter 'tua'; did you mean tau"),
    (dict(starts=0), r"starts = 0: give 1 or more starting points"),
    (dict(starts=2.0), r"starts = 2\.0: give 1 or more"),
    (dict(seed=-1), r"seed = -1: give a non-negative integer"),
    (dict(max_nfev=0), r"max_nfev = 0: give 1 or more residual evaluations"),
    (dict(workers=0), r"workers = 0: give 1 or more threads, or None"),
    (dict(check="yes"), r"check = 'yes': give True or False"),
    (dict(loop_sensors=None), r"loop_sensors = None: give True or False"),
    (dict(bootstrap=1), r"bootstrap = 1: give 0 \(none\) or 2 or more replicates"),
    (dict(bootstrap=-3), r"bootstrap = -3: give 0 \(none\) or 2 or more"),
    (dict(bootstrap=True), r"bootstrap = True: give 0"),
    (dict(profile=-1), r"profile = -1: give the number of parameters to profile"),
    (dict(profile=["k_e"]), r"profile: k_e is not among the fitted parameters \(tau\)"),
    (dict(profile=["tau", "tau"]), r"profile: tau is listed twice"),
    (dict(bounds={"k_e": (3e4, 1e5)}), r"bounds: k_e is not among the fitted parameters "
                                         r"\(tau\); fit it or drop its bounds"),
    (dict(bounds={"tau": 0.03}), r"bounds of tau = 0\.03: give \(low, high\) in SI"),
    (dict(bounds={"tau": (0.04, 0.05)}), r"parameter tau: start value 0\.03 is outside its "
                                         r"bounds \[0\.04, 0\.05\]; change the start"),
    (dict(bounds={"tau": (0.0, math.inf)}), r"bounds \[0, inf\] must be finite"),
    (dict(params="rig.toml"), r"params = str: give an ActuatorParameters"),
]


@pytest.mark.parametrize("change, match", BAD, ids=[m[:24] for _, m in BAD])
def test_bad_hyperparameters_refused_at_fit(change, match):
    """Refused by fit, before the records are read (the path does not exist), in one
    line that names the setting and says what to give."""
    cal = Calibrator(**{"fit_parameters": ["tau"], **change})
    with pytest.raises(HydroqftError, match=match) as err:
        cal.fit(["no-such-log.csv"])
    assert "\n" not in str(err.value)
    assert not hasattr(cal, "result_")


def test_bad_records_refused(open_record):
    with pytest.raises(HydroqftError, match=r"give a list of records or log files"):
        Calibrator(["tau"]).fit("log.csv")
    with pytest.raises(HydroqftError, match=r"calibrate needs at least one record"):
        Calibrator(["tau"]).fit([])
    with pytest.raises(HydroqftError, match=r"record names repeat \(open, open\)"):
        Calibrator(["tau"]).fit(open_record * 2)


def test_bounds_by_field_name_and_defaults():
    """Bounds keyed by field name apply to the symbol (before the split they were
    silently ignored); without bounds, the plausible range."""
    common = dict(params=NOISY, starts=1, seed=0, max_nfev=300, workers=None, check=True,
                  bootstrap=0, profile=0, loop_sensors=True)
    s = validate_settings(fit_parameters=["valve_time_constant", "k_e"],
                          bounds={"valve_time_constant": (0.02, 0.05)}, **common)
    assert s.symbols == ("tau", "k_e")
    assert s.scales == (ParameterScale("tau", 0.02, 0.05),
                        ParameterScale("k_e", *parameter_bounds("k_e", NOISY)))
    assert s.z0[0] == pytest.approx(math.log(0.03 / 0.02) / math.log(0.05 / 0.02), rel=1e-14)


# ------------------------------------------------------------------------------- the steps
def test_scale_round_trip_and_intervals():
    log = ParameterScale("tau", 0.02, 0.04)
    lin = ParameterScale("x_star", -0.1, 0.1)
    for sc, value in ((log, 0.03), (lin, 0.025)):
        assert sc.to_value(sc.to_z(value)) == pytest.approx(value, rel=1e-14)
        assert sc.to_value(0.0) == pytest.approx(sc.low) and sc.to_value(1.0) == \
            pytest.approx(sc.high)
    # log scale: +-half in z is a factor (high/low)^half either way; sd in SI value * sd dlog
    (lo, hi), sd = log.interval(0.03, 0.5, 0.1)
    assert (lo, hi) == pytest.approx((0.03 / math.sqrt(2.0), 0.03 * math.sqrt(2.0)),
                                     rel=1e-14)
    assert sd == pytest.approx(0.03 * 0.1 * math.log(2.0), rel=1e-14)
    (lo, hi), sd = lin.interval(0.025, 0.25, 0.1)
    assert (lo, hi) == pytest.approx((-0.025, 0.075), rel=1e-14) and sd == pytest.approx(0.02)
    # a linear interval stops at the physical lower limit (p_e >= -101325 Pa)
    (lo, hi), _ = ParameterScale("p_e", -101325.0, 98675.0).interval(-1325.0, 0.6, 0.3)
    assert lo == -101325.0 and hi == pytest.approx(-1325.0 + 0.6 * 2e5, rel=1e-14)


class _Linear:
    """r(z) = A z - b: a least-squares problem with a known solution."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = a, b

    def residuals(self, z: np.ndarray) -> np.ndarray:
        return self.a @ z - self.b


def test_jacobian_and_levenberg_marquardt_on_linear_least_squares():
    rng = np.random.default_rng(5)
    a = rng.standard_normal((40, 3))
    z_true = np.array([0.3, 0.55, 0.7])
    b = a @ z_true + 0.01 * rng.standard_normal(40)
    problem = _Linear(a, b)
    z = np.array([0.5, 0.02, 0.99])                     # one-sided differences at the ends
    assert np.allclose(jacobian(problem, z, problem.residuals(z), DIFF_STEP), a, rtol=0,
                       atol=1e-12)
    ref = np.linalg.lstsq(a, b, rcond=None)[0]
    z_fit, cost = levenberg_marquardt(problem, np.full(3, 0.5), 300)
    assert np.allclose(z_fit, ref, atol=1e-6)
    r = a @ ref - b
    assert cost == pytest.approx(float(r @ r), rel=1e-9)
    z_ms, cost_ms, tried = multistart(problem, np.full(3, 0.5), 5, 0, 300)
    assert tried == 5 and cost_ms <= cost * (1 + 1e-12) and np.allclose(z_ms, ref, atol=1e-6)


def test_correlation_inflation_of_an_ar1_series():
    class _One:
        records = [type("R", (), {"t": np.zeros(20000), "outputs": ("x",)})()]

    rng = np.random.default_rng(1)
    e = rng.standard_normal(20000)
    r = np.empty_like(e)
    r[0] = e[0]
    for k in range(1, e.size):
        r[k] = 0.6 * r[k - 1] + e[k]
    assert correlation_inflation(_One(), r) == pytest.approx(1.6 / 0.4, rel=0.05)
    assert correlation_inflation(_One(), e) == pytest.approx(1.0, abs=0.03)


def test_record_leverage_against_the_closed_form_and_a_direct_inverse():
    # orthogonal columns: sd_j = 1 / sqrt(sum of squares), so the ratios are closed form;
    # only record 0 sees parameter 1
    a0, b0, a1 = 3.0, 2.0, 4.0
    parts = [np.array([[a0, 0.0], [0.0, b0]]), np.array([[a1, 0.0], [0.0, 0.0]])]
    lev = record_leverage(parts)
    assert lev[0][0] == pytest.approx(math.hypot(a0, a1) / a1, rel=1e-12)
    assert lev[0][1] == math.inf
    assert lev[1][0] == pytest.approx(math.hypot(a0, a1) / a0, rel=1e-12)
    assert lev[1][1] == pytest.approx(1.0, rel=1e-12)
    # correlated columns: the ratios of sqrt(diag(inv(J^T J))) computed directly
    rng = np.random.default_rng(3)
    parts = [rng.standard_normal((n, 3)) @ np.array([[1, 0.8, 0], [0, 1, 0.5], [0, 0, 1]])
             for n in (7, 12, 30)]

    def sd(rows):
        j = np.vstack(rows)
        return np.sqrt(np.diag(np.linalg.inv(j.T @ j)))

    full = sd(parts)
    for i, got in enumerate(record_leverage(parts)):
        want = sd([p for k, p in enumerate(parts) if k != i]) / full
        assert np.allclose(got, want, rtol=1e-9)
        assert np.all(got >= 1.0 - 1e-12)      # data removed never tightens an estimate
    # a parameter no record determines: NaN for every record
    lev = record_leverage([np.array([[1.0, 0.0]]), np.array([[2.0, 0.0]])])
    assert all(math.isnan(v[1]) for v in lev)
