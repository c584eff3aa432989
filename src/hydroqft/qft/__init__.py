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
from hydroqft.qft.design import analyze, design  # noqa: E402
from hydroqft.qft.design_file import load_design  # noqa: E402
from hydroqft.qft.problem import DesignProblem  # noqa: E402
from hydroqft.qft.refine import RefinementSettings  # noqa: E402
from hydroqft.qft.result import DesignResult  # noqa: E402

__all__ += ["DesignProblem", "DesignResult", "RefinementSettings", "analyze", "design",
            "load_design"]

# moved in 0.3: the rig-closed design loop is a study, the loop shaper a front end
from hydroqft._deprecated import redirect  # noqa: E402

__getattr__, _dir = redirect(__name__, "hydroqft.qft.design", names={
    "design_on_rig": "hydroqft.studies.rig_design",
    "RigDesignResult": "hydroqft.studies.rig_design",
    "RigRound": "hydroqft.studies.rig_design",
    "shape": "hydroqft.shaper"})
del redirect
