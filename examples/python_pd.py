"""A controller written in plain Python (no numba): the protocol every engine path accepts.

It runs wherever a compiled law does (``simulate``, the digital loop and the guard,
continuous mode, campaigns through worker processes), about 25x slower, because the engine
calls it from Python once per control period::

    antiswing simulate exp1 --controller examples/python_pd.py:PythonPD
    antiswing campaign exp1 --n 50 --controllers pd,examples/python_pd.py:PythonPD \\
        --vary plant.payload_mass=0.5:3 --out runs/python-pd

``bind`` receives the run's rail and nominal model (the same source of truth the built-in
laws get), so the target x_f is the scenario's.
"""

import copy

import numpy as np

import antiswing as asw


class PythonPD(asw.Controller):
    """``F = -k_p (x - x_f) - k_d xdot`` in Python."""

    name = "python-pd"

    def __init__(self, k_p: float = 10.0, k_d: float = 20.0):
        self.k_p = float(k_p)
        self.k_d = float(k_d)
        self.target = 0.0  # set by bind() from the run's rail
        super().__init__()

    def bind(self, rail, model):
        """A copy aimed at the run's target x_f [m]."""
        new = copy.copy(self)
        new.target = rail.target
        return new

    def law(self, t, state, internal):
        x, xdot = state[0], state[1]
        return -self.k_p * (x - self.target) - self.k_d * xdot, np.zeros(0)
