"""Controllers: the paper's adaptive law (11)-(12), active control (45), SMC of [36], a PD
baseline, and the protocol for your own."""

from .active import ActiveController, ActiveGains, closed_loop_eigenvalues, lqr_gains
from .adaptive import AdaptiveController, AdaptiveGains
from .base import BuiltinController, Controller
from .compiled import CompiledController, gain
from .open_loop import OpenLoopController
from .operator import OperatorController
from .pd import PDController, PDGains
from .scheduled import ScheduledLQRController, ScheduledLQRGains
from .smc import SMCController, SMCGains

#: Built-in controllers by their scenario/CLI name.
CONTROLLERS = {
    "pd": PDController,
    "adaptive": AdaptiveController,
    "active": ActiveController,
    "smc": SMCController,
    "lqr_scheduled": ScheduledLQRController,
}

__all__ = [
    "CONTROLLERS", "ActiveController", "ActiveGains", "AdaptiveController", "AdaptiveGains",
    "BuiltinController", "CompiledController", "Controller", "OpenLoopController", "OperatorController",
    "PDController", "PDGains", "SMCController", "SMCGains", "ScheduledLQRController",
    "ScheduledLQRGains",
    "closed_loop_eigenvalues", "gain", "lqr_gains",
]
