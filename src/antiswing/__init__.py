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
    "CONTROLLERS", "ActiveController", "AdaptiveController", "Controller", "Disturbance",
    "FrictionParams", "InitialParams", "InputError", "ModelParams", "PDController",
    "PlantParams", "RailParams", "SMCController", "SimulationResult", "SimulationSettings",
    "closed_loop_eigenvalues", "lqr_gains", "simulate", "__version__",
]


def __getattr__(name):
    # scenario helpers are imported lazily so `import antiswing` stays light
    if name in ("linearize", "as_nlsys"):
        from . import interop

        return getattr(interop, name)
    if name in ("load_scenario", "Scenario", "simulate_scenario", "bundled_scenarios"):
        from . import scenario

        return getattr(scenario, name)
    raise AttributeError(name)
