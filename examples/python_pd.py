"""A controller written in plain Python (no numba): the protocol every engine path accepts.

It runs wherever a compiled law does (``simulate``, the digital loop and the guard,
continuous mode), about 25x slower, because the engine calls it from Python once per control
period::

    antiswing simulate exp1 --controller examples/python_pd.py:PythonPD
"""

import numpy as np

import antiswing as asw


class PythonPD(asw.Controller):
    """``F = -k_p (x - x_f) - k_d xdot`` in Python; the rail's target comes from the run."""

    name = "python-pd"

    def __init__(self, k_p: float = 10.0, k_d: float = 20.0, target: float = 0.3):
        self.k_p = float(k_p)
        self.k_d = float(k_d)
        self.target = float(target)
        super().__init__()

    def law(self, t, state, internal):
        x, xdot = state[0], state[1]
        return -self.k_p * (x - self.target) - self.k_d * xdot, np.zeros(0)
