"""QFT design engine: plant templates, specifications and bounds on ``L0``."""

from hydroqft.qft.bounds import (
    BoundSet,
    IntervalBound,
    bound_change_db,
    compute_bounds,
    converged_bounds,
)
from hydroqft.qft.specs import (
    BoundGrid,
    ControlEffort,
    InputDisturbance,
    LoopResponse,
    QuadraticSpec,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Spec,
    Tracking,
    weight_magnitude,
)
from hydroqft.qft.templates import PlantFamily

__all__ = ["BoundGrid", "BoundSet", "ControlEffort", "InputDisturbance", "IntervalBound",
           "LoopResponse", "PlantFamily", "QuadraticSpec", "RobustStability",
           "SensorNoise", "Sensitivity", "Spec", "Tracking", "bound_change_db",
           "compute_bounds", "converged_bounds", "weight_magnitude"]

from hydroqft.qft.analysis import (  # noqa: E402
    FamilyStability,
    FamilyStepResponses,
    SpecCheck,
    StabilityReport,
    VerificationResult,
    family_stability,
    family_step_responses,
    loop_check,
    nominal_stability,
    verify,
)
from hydroqft.qft.prefilter import (  # noqa: E402
    PrefilterBand,
    PrefilterFit,
    fit_prefilter,
    prefilter_band,
)

__all__ += ["FamilyStability", "FamilyStepResponses", "PrefilterBand", "PrefilterFit",
            "SpecCheck", "StabilityReport", "VerificationResult", "family_stability",
            "family_step_responses", "fit_prefilter", "loop_check", "nominal_stability",
            "prefilter_band", "verify"]
from hydroqft.qft.loopshaping import ControllerStructure, LoopShapingResult, shape_loop  # noqa: E402
from hydroqft.qft.time_specs import step_figures, tracking_models  # noqa: E402

__all__ += ["ControllerStructure", "LoopShapingResult", "shape_loop", "step_figures",
            "tracking_models"]
from hydroqft.qft.rig_design import RigDesignResult, RigRound, design_on_rig  # noqa: E402

__all__ += ["RigDesignResult", "RigRound", "design_on_rig"]


def shape(design, *, port: int = 0, open_browser: bool = False, save_path=None):
    """Open ``design`` in the interactive loop shaper (returns at once; see docs/shaper).

    Parameters
    ----------
    design : Design, str or path-like
        The design problem, a design file or a shipped name (``"force_nonlinear"``).
    port : int
        TCP port on 127.0.0.1 (0: any free one).
    open_browser : bool
        Open the page in the system's browser.
    save_path : str or path-like, optional
        Where "save" writes the design file (default ``<name>_shaped.toml``).

    Returns
    -------
    hydroqft.shaper.ShaperHandle
        ``.url`` (with its token) and ``.stop()``; usable from a notebook.
    """
    from hydroqft.shaper.server import serve

    return serve(design, port=port, open_browser=open_browser, save_path=save_path)


__all__ += ["shape"]
