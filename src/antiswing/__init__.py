"""antiswing: adaptive anti-swing control of overhead cranes with a limited rail.

Implements Sun, Fang & Chen, *Adaptive antiswing control for cranes in the presence of
rail length constraints and uncertainties*: the crane of eqs. (1)-(3), the adaptive
controller (11)-(12), the comparators (45) and SMC of [36], a sampled (digital) and a
continuous simulation mode, scenarios, metrics and a CLI.
"""

from .controllers import (
    CONTROLLERS,
    ActiveController,
    AdaptiveController,
    Controller,
    PDController,
    SMCController,
    closed_loop_eigenvalues,
    lqr_gains,
)
from .engine import SimulationResult, simulate
from .errors import InputError
from .params import (
    Disturbance,
    FrictionParams,
    InitialParams,
    ModelParams,
    PlantParams,
    RailParams,
    SimulationSettings,
)

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS", "ActiveController", "AdaptiveController", "Campaign", "Controller",
    "Disturbance", "FrictionParams", "InitialParams", "InputError", "ModelParams",
    "PDController", "PlantParams", "RailParams", "SMCController", "Scenario",
    "SimulationResult", "SimulationSettings", "bundled_scenarios",
    "as_nlsys", "closed_loop_eigenvalues", "linearize", "load_scenario", "lqr_gains", "plot",
    "run_campaign", "simulate",
    "simulate_scenario", "__version__",
]

#: Public names imported on first use (``import antiswing`` stays light): name -> module.
_LAZY = {"load_scenario": "scenario", "Scenario": "scenario",
         "simulate_scenario": "scenario", "bundled_scenarios": "scenario",
         "plot": "plotting", "run_campaign": "api_campaign", "Campaign": "api_campaign",
         "linearize": "interop", "as_nlsys": "interop"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'antiswing' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
