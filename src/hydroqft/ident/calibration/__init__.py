"""Calibrate the nonlinear model (the virtual rig) from measured logs.

:class:`Calibrator` is the estimator (``Calibrator(["tau", "k_e"], starts=3).fit(records)``
returns itself with ``result_``, ``params_``, ``estimates_``, ... set) and
:func:`calibrate` the one-call form (``Calibrator(...).fit(records).result_``).  One
module per step: :mod:`.settings` (the hyperparameters checked, the records prepared),
:mod:`.space` (bounds and scaling), :mod:`.runs` (the model runs of a record),
:mod:`.problem` (the residuals), :mod:`.optimize` (the multi-start fit),
:mod:`.uncertainty` (the Jacobian region, intervals, verdicts), :mod:`.profile`,
:mod:`.bootstrap`, :mod:`.estimator`; :mod:`.logs` reads the records and :mod:`.result`
holds what the fit found.

The fit runs the compiled rig for every record (open-loop voltage input, or a
closed-loop position or force step with a controller of :mod:`hydroqft.controllers.library`)
and minimizes the weighted output error

    J(theta) = sum_records w_r sum_channels sum_k ((y_sim,k(theta) - y_meas,k) / sigma_rc)^2

over the chosen parameters theta (thesis symbols) by bounded nonlinear least squares
(a projected Levenberg-Marquardt on the scaled box with finite-difference Jacobians over
5 % of each range: scipy's ``least_squares`` with its trust region stalls on the small
jumps of a stick-slip rig's output error).

* **Scaling and bounds.** Each parameter moves in z in [0, 1] across its plausible
  range (:func:`parameter_bounds`): logarithmically for a positive lower bound,
  linearly otherwise.
* **Noise scale.** sigma_rc of each record and channel is estimated from the data
  (robust MAD of second differences, floored by the sensor's quantization step
  lsb/sqrt(12) and 1e-4 of the channel's spread), so channels in different units weigh
  by their information, not their magnitude.
* **Model runs.** Closed-loop records run with the rig's sensors in the feedback path
  (quantization, and noise of a fixed seed: the dither the real loop had) and the
  model's true outputs are compared with the logs (``loop_sensors=False``: ideal
  sensors throughout); the RK4 step count per sample is fixed for
  the whole fit (1.5 x the automatic choice at the start, plus 1), so the output error
  is a smooth function of theta.  Records run in parallel threads (the compiled loop
  releases the GIL).  Stick/slip decisions make the output error jump on fine scales,
  so derivatives are finite differences over :data:`DIFF_STEP` of the range.
* **Multi-start.** From the start values and ``starts - 1`` scrambled Sobol' points of
  the scaled box (seeded); the lowest cost wins.
* **Uncertainty.** From the central-difference Jacobian J of the scaled residuals at
  the optimum: the 95 % region is Delta J <= t^2 kappa s^2 + rho, i.e. covariance
  (kappa s^2 + rho / t^2) (J^T J)^+, with s^2 = J_min / (N - p), kappa the AR(1)
  inflation for serially correlated residuals (model error is low-frequency, so the N
  residuals carry fewer independent errors) and rho the roughness of J (its largest
  departure from the Gauss-Newton model ``||r + J dz||^2`` within the derivative step:
  stick/slip decisions make J jump, and an optimum is not resolved below its jumps),
  measured at random points of the 95 % region itself (the noise-only region, then the
  region it widens to; each coordinate within the derivative step);
  95 % intervals with
  Student's t, mapped back through the scaling (asymmetric for log-scaled parameters).
  A parameter is *not identifiable* when it lies along a singular direction of J
  (singular value below 1e-6 of the largest) or its standard error in z exceeds
  :data:`UNDETERMINED_SD` (the interval would span most of the plausible range); it is
  reported without an interval.

Optionally:

* ``bootstrap=B``: a moving-block residual bootstrap over segments.  Each replicate
  adds, to the fitted outputs, the fit's residuals resampled in blocks (per record and
  channel; block length from the residuals' lag-1 autocorrelation, so serially correlated
  model error is resampled as such) and refits by one Gauss-Newton step from the
  estimate on the smoothed model (the same central-difference Jacobian).  A full local
  refit cannot be used: the output error of a stick-slip rig jumps on every scale (a
  step of 1e-4 of the range in the position-step record changes J by thousands), so
  refits started at the estimate never accept a step and the intervals collapse to a
  point.  The bootstrap interval is estimate +- t x sqrt(var of the steps + the
  roughness term of the Jacobian region), in the scaled coordinates: the block
  resampling replaces the AR(1) factor, the jumps are accounted for as in the Jacobian
  region.
* ``profile=K`` (or a list of symbols): profile likelihoods of the K worst-determined
  parameters (largest scaled standard error, undetermined ones first), and of every
  estimate at a bound with the parameters it correlates with (|rho| > 0.8).  The parameter
  is stepped outward from its estimate on a grid and the others are re-optimized at every
  point; the profile interval is where the cost increase Delta J crosses the same 95 %
  threshold as the Jacobian region (t^2 kappa s^2 + rho).  A side that does not cross
  before the bound is *open*; a profile open on both sides is *flat*: the data do not
  determine the parameter, and it is reported without an interval whatever the
  Jacobian said.  A profile that closes overrides an undetermined Jacobian verdict (its
  interval is then the profile's).  A profile that finds a cost below the fit's by more
  than the 95 % threshold restarts the fit from that point once (the Jacobian, the
  roughness and the profiles are then computed again; a note says so); a smaller drop
  is the jitter of a rough output error, statistically the same fit.
"""

from hydroqft.ident.calibration.estimator import Calibrator, NotFittedError, calibrate
from hydroqft.ident.calibration.logs import CalibrationRecord, LogError, read_log, write_log
from hydroqft.ident.calibration.profile import PROFILE_POINTS
from hydroqft.ident.calibration.result import CalibrationResult, ParameterProfile, RecordFit
from hydroqft.ident.calibration.runs import record_setup, simulate_record
from hydroqft.ident.calibration.space import (
    DIFF_STEP,
    RANK_TOL,
    UNDETERMINED_SD,
    parameter_bounds,
)

__all__ = ["DIFF_STEP", "PROFILE_POINTS", "RANK_TOL", "UNDETERMINED_SD", "CalibrationRecord",
           "CalibrationResult", "Calibrator", "LogError", "NotFittedError", "ParameterProfile",
           "RecordFit", "calibrate", "parameter_bounds", "read_log", "record_setup",
           "simulate_record", "write_log"]
