"""A compiled PD law, written as a user would: the same law and default gains as the
built-in ``pd``, so its runs and campaign rows equal the built-in's bit for bit.

Run it from the command line::

    antiswing simulate exp1 --controller examples/compiled_pd.py:MyPD
    antiswing campaign exp1 --n 200 --controllers pd,examples/compiled_pd.py:MyPD \\
        --vary plant.payload_mass=0.5:3 --out runs/my-pd
    antiswing simulate exp1 --controller examples/compiled_pd.py:MyPD \\
        --set controller.my-pd.k_p=12

or from Python: ``asw.simulate(MyPD(k_p=12), ...)``.
"""

import antiswing as asw


class MyPD(asw.CompiledController):
    """PD on the trolley position: ``F = -k_p (x - x_f) - k_d xdot``."""

    name = "my-pd"
    gains = {"k_p": asw.gain(10.0, gt=0, unit="N/m"),
             "k_d": asw.gain(20.0, ge=0, unit="N s/m")}
    telemetry_names = ("position_error",)
    telemetry_units = ("m",)

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        return -gains[0] * (x - ctx[asw.CTX_TARGET]) - gains[1] * xdot

    @staticmethod
    def telemetry_values(t, x, xdot, theta, thetadot, gains, ctx, z, out):
        out[0] = x - ctx[asw.CTX_TARGET]


class PIDWithSwingDamping(asw.CompiledController):
    """A PID on the position with swing damping and an integrator state (an example of
    internal state: ``z[0]`` integrates the position error)."""

    name = "pid-swing"
    gains = {"k_p": asw.gain(20.0, gt=0, unit="N/m"),
             "k_i": asw.gain(2.0, ge=0, unit="N/(m s)"),
             "k_d": asw.gain(25.0, ge=0, unit="N s/m"),
             "k_theta": asw.gain(-10.0, unit="N s/rad")}
    states = {"integral": 0.0}

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        e = x - ctx[asw.CTX_TARGET]
        zdot[0] = e
        return -gains[0] * e - gains[1] * z[0] - gains[2] * xdot - gains[3] * thetadot
