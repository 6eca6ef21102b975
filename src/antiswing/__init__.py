"""antiswing: adaptive anti-swing control of overhead cranes with a limited rail.

Implements Sun, Fang & Chen, *Adaptive antiswing control for cranes in the presence of
rail length constraints and uncertainties*: the crane of eqs. (1)-(3), the adaptive
controller (11)-(12), the comparators (45) and SMC of [36], a sampled (digital) and a
continuous simulation mode, scenarios, metrics and a CLI.

Every public name is imported on first use (PEP 562), so ``import antiswing`` and the
command line's ``--help`` or input errors do not pay for numba, pydantic or scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public name -> the submodule that defines it
_LAZY = {
    "CONTROLLERS": ".controllers", "ActiveController": ".controllers",
    "AdaptiveController": ".controllers", "Controller": ".controllers",
    "PDController": ".controllers", "SMCController": ".controllers",
    "closed_loop_eigenvalues": ".controllers", "lqr_gains": ".controllers",
    "SimulationResult": ".engine", "simulate": ".engine",
    "InputError": ".errors",
    "Disturbance": ".params", "FrictionParams": ".params", "InitialParams": ".params",
    "ModelParams": ".params", "PlantParams": ".params", "RailParams": ".params",
    "SimulationSettings": ".params",
    "load_scenario": ".scenario", "Scenario": ".scenario",
    "simulate_scenario": ".scenario", "bundled_scenarios": ".scenario",
    "plot": ".plotting", "animate": ".animation",
    "run_campaign": ".api_campaign", "Campaign": ".api_campaign",
    "linearize": ".interop", "as_nlsys": ".interop",
    "CompiledController": ".controllers.compiled", "gain": ".controllers.compiled",
    "CTX_TARGET": ".controllers.compiled",
    "CTX_LIMIT": ".controllers.compiled",
    "CTX_DISTANCE": ".controllers.compiled",
    "CTX_TROLLEY_MASS": ".controllers.compiled",
    "CTX_PAYLOAD_MASS": ".controllers.compiled",
    "CTX_ROPE_LENGTH": ".controllers.compiled",
    "CTX_GRAVITY": ".controllers.compiled",
    "CTX_PIVOT_DAMPING": ".controllers.compiled",
    "CTX_SMOOTHING": ".controllers.compiled",
    "N_CTX": ".controllers.compiled",
    "resolve_controller": ".laws", "OpenLoopController": ".controllers.open_loop",
    "OperatorController": ".controllers.operator",
    "Crane": ".stepping",
}

__all__ = [
    "CONTROLLERS", "ActiveController", "AdaptiveController", "Campaign", "CompiledController",
    "Controller", "Crane", "animate", *(
        "CTX_TARGET", "CTX_LIMIT", "CTX_DISTANCE", "CTX_TROLLEY_MASS", "CTX_PAYLOAD_MASS",
        "CTX_ROPE_LENGTH", "CTX_GRAVITY", "CTX_PIVOT_DAMPING", "CTX_SMOOTHING", "N_CTX"),
    "Disturbance", "FrictionParams", "InitialParams", "InputError", "ModelParams",
    "OpenLoopController",
    "OperatorController",
    "PDController", "PlantParams", "RailParams", "SMCController", "Scenario",
    "SimulationResult", "SimulationSettings", "as_nlsys", "bundled_scenarios",
    "closed_loop_eigenvalues", "linearize", "load_scenario", "lqr_gains", "plot",
    "gain", "resolve_controller", "run_campaign", "simulate", "simulate_scenario",
    "__version__",
]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load on first use
    from .animation import render_animation as animate  # noqa: F401
    from .controllers import (  # noqa: F401
        CONTROLLERS,
        ActiveController,
        AdaptiveController,
        Controller,
        PDController,
        SMCController,
        closed_loop_eigenvalues,
        lqr_gains,
    )
    from .controllers.compiled import CompiledController, gain  # noqa: F401
    from .engine import SimulationResult, simulate  # noqa: F401
    from .errors import InputError  # noqa: F401
    from .params import (  # noqa: F401
        Disturbance,
        FrictionParams,
        InitialParams,
        ModelParams,
        PlantParams,
        RailParams,
        SimulationSettings,
    )
    from .stepping import Crane  # noqa: F401


#: submodules that ``import antiswing`` used to load as a side effect; still reachable as
#: attributes (``antiswing.dynamics``) without an explicit import
_SUBMODULES = {"controllers", "digital", "dynamics", "engine", "errors", "guard", "metrics",
               "params", "rng", "scenario", "state"}


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'antiswing' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later lookups are plain attribute reads
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
