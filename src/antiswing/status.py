"""Status and stop-reason codes of a run, and the stop test every loop applies.

Shared by the generated sampled loops (:mod:`antiswing.loop`), the continuous mode and the
result objects of :mod:`antiswing.engine`.
"""

from __future__ import annotations

import math

from ._jit import kernel

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_SOLVER_FAILED = 2
STATUS_NAMES = ("ok", "diverged", "solver_failed")

REASON_NONE = 0
REASON_NONFINITE_STATE = 1
REASON_HARD_STOP = 2
REASON_SWING_LIMIT = 3
REASON_NONFINITE_FORCE = 4
REASON_NONFINITE_RATE = 5
REASON_NONFINITE_RHS = 6
REASON_SLACK_ROPE = 7  # the hoisting plant (antiswing.hoist): rope tension (H7) <= 0
REASON_ROPE_RANGE = 8  # the hoisting plant: l left [hoist.min_length, hoist.max_length]
REASON_TEXT = ("", "non-finite state", "|x| reached the hard stop",
               "|theta| reached max_swing_deg", "non-finite control force",
               "non-finite internal rate dz/dt of the controller",
               "non-finite state derivative (the model overflows at these values)",
               "slack rope: the rope tension (H7) reached <= 0, where the taut-rope model "
               "of antiswing.hoist no longer holds",
               "the rope length left [hoist.min_length, hoist.max_length]")


@kernel
def stop_reason(x, xdot, theta, thetadot, stop, max_swing):
    # one expression (no early returns): the lane kernel (antiswing.lanes) turns its
    # conditional expressions into selects and runs it vectorised over lanes
    finite = (math.isfinite(x) & math.isfinite(xdot) & math.isfinite(theta)
              & math.isfinite(thetadot))
    return (REASON_NONFINITE_STATE if not finite
            else (REASON_HARD_STOP if abs(x) >= stop
                  else (REASON_SWING_LIMIT if abs(theta) >= max_swing else REASON_NONE)))
