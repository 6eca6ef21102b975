"""Identify the crane's parameters from a logged move (``antiswing identify``).

A log is a CSV file with a header row and one row per sampled instant.  Accepted columns
(names as ``antiswing simulate ... --out DIR`` writes them; other columns are ignored):

===================  ======  ==========================================================
column               unit    use
===================  ======  ==========================================================
``time``             s       sampling instants, strictly increasing (required)
``force``            N       force applied to the trolley, held from each row to the next
``command``          N       commanded force: the input when ``force`` is absent; with
                             both, the drive's delay and lag are fitted (:func:`fit_drive`)
``x_measured``       m       trolley position as measured (preferred over ``x``)
``x``                m       trolley position (required unless ``x_measured`` is given)
``theta_measured``   rad     swing angle as measured (preferred over ``theta``)
``theta``            rad     swing angle; optional (without it only x is fitted)
===================  ======  ==========================================================

One of ``force``/``command`` is required.  A column name may carry its unit as the
pandas export writes it (``"x [m]"``); a unit other than the one above is refused.

Method (the assumptions are listed in docs/IDENTIFY.md and in ``identify.json``): the
logged force is held constant from each row to the next (zero-order hold, exact for a
sampled-mode log of antiswing) and drives the crane of eqs. (1)-(3), integrated by the
one RK4 kernel of :mod:`antiswing.dynamics` with ``substeps`` steps per log interval.
``scipy.optimize.least_squares`` minimises the residuals of x and theta, each channel
weighted by the inverse of its residual RMS (a first pass with unit-free scale weights,
then weighted passes until the noise levels settle), over the rope length l, the payload
mass m, the trolley mass M, the friction f_r0 and k_r, the pivot damping d and the
initial state (nuisance parameters); a first pass whose residuals are far from white (a
local minimum) is repeated from other starts.  eps is fixed at the base scenario's value
and g is taken as known.  Confidence intervals are Wald intervals from a sandwich
covariance whose error covariance is quantisation-aware (:func:`quantised_covariance`:
a channel on a grid of counts has rounding errors correlated through its signal, e.g.
one error for all the rows a trolley stands still), or, on request, the Gauss-Newton
covariance ``s^2 (J^T J)^-1``.  Both masses are identifiable (not only m/M) because the
force is known in
newtons.  The fit runs its own compiled loop over the kernel rather than
``asw.simulate`` with an ``OpenLoopController``, because it evaluates the model thousands
of times on the log's own (possibly non-uniform) instants; docs/IDENTIFY.md says why.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._jit import kernel
from .digital import drive_step
from .dynamics import plant_constants, rk4_step_c
from .errors import InputError, short_repr
from .params import N_PLANT, P_EPS, P_FR0, P_KR, P_M, P_d, P_g, P_l, P_m

#: Files ``identify --out DIR`` writes.
OUTPUTS = {"identified.toml": "file", "identify.json": "file", "residuals.png": "file"}

#: The physical parameters fitted, in order: (key, scenario key, unit, packed slot).
PARAMETERS = (
    ("rope_length", "plant.rope_length", "m", P_l),
    ("payload_mass", "plant.payload_mass", "kg", P_m),
    ("trolley_mass", "plant.trolley_mass", "kg", P_M),
    ("friction_static", "friction.static", "N", P_FR0),
    ("friction_quadratic", "friction.quadratic", "N s^2/m^2", P_KR),
    ("pivot_damping", "plant.pivot_damping", "N m s", P_d),
)
#: The initial state, fitted as nuisance parameters.
NUISANCE = (("x0", "m"), ("xdot0", "m/s"), ("theta0", "rad"), ("thetadot0", "rad/s"))

#: Fewest rows of a log (below this nothing is identified).
MIN_ROWS = 50
#: Longest log [rows] (memory and time stay bounded: one fit is O(rows) per evaluation).
MAX_ROWS = 200_000
#: Most fits of the weighting loop (weights = the residual RMS of the previous fit).
MAX_PASSES = 5
#: A relative interval half-width above this flags a parameter as not identified.
UNIDENTIFIED_REL = 1.0

_UNITS = {"time": "s", "force": "N", "command": "N", "x": "m", "x_measured": "m",
          "theta": "rad", "theta_measured": "rad"}


@dataclass
class Log:
    """A validated log: arrays of equal length ``n``.

    Attributes
    ----------
    time : ndarray
        [s], strictly increasing.
    force : ndarray
        [N], the input held from each row to the next.
    x : ndarray
        [m].
    theta : ndarray or None
        [rad]; None if the log has no angle.
    command : ndarray or None
        [N], the commanded force when the log has both ``command`` and ``force``.
    sources : dict
        Which column fed each signal (``{"x": "x_measured", ...}``).
    """

    time: np.ndarray
    force: np.ndarray
    x: np.ndarray
    theta: np.ndarray | None
    command: np.ndarray | None = None
    sources: dict = field(default_factory=dict)


def _bare(name: str) -> tuple[str, str | None]:
    name = name.strip()
    if name.endswith("]") and "[" in name:
        base, unit = name[:-1].split("[", 1)
        return base.strip(), unit.strip()
    return name, None


def read_log(path) -> Log:
    """Read and validate a log CSV (see the module docstring for its columns).

    Raises
    ------
    InputError
        One line: missing file, missing column (named), a non-number or NaN (row and
        column named), time not strictly increasing, too few rows.
    """
    p = Path(path)
    shown = short_repr(str(path))
    if not p.exists():
        raise InputError(f"LOG = {shown}: no such file")
    if p.is_dir():
        raise InputError(f"LOG = {shown}: is a folder, not a CSV file")
    try:
        fh = open(p, newline="", encoding="utf-8")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise InputError(f"LOG = {shown}: cannot be read ({exc.strerror})") from None
    with fh:
        try:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise InputError(f"LOG = {shown}: is empty (a header row time,force,x,theta "
                                 "and data rows are needed)")
            cols = {}
            for i, raw in enumerate(header):
                name, unit = _bare(raw)
                if name in _UNITS:
                    if unit is not None and unit != _UNITS[name]:
                        raise InputError(f"LOG column {short_repr(raw)}: unit {unit!r} is not "
                                         f"accepted; {name} must be in [{_UNITS[name]}]")
                    cols.setdefault(name, i)
            missing = [n for n, alts in (("time", ("time",)), ("force", ("force", "command")),
                                         ("x", ("x", "x_measured")))
                       if not any(a in cols for a in alts)]
            if missing:
                want = {"time": "time [s]", "force": "force or command [N]",
                        "x": "x or x_measured [m]"}
                raise InputError(f"LOG = {shown}: missing column(s) "
                                 f"{', '.join(want[m] for m in missing)} (found: "
                                 f"{short_repr(','.join(header))})")
            # only the columns used are kept, as floats, while reading (memory stays
            # O(rows x used columns) whatever else the log holds)
            data = {name: [] for name in cols}
            for row in reader:
                if not row or all(not c.strip() for c in row):
                    continue
                for name, j in cols.items():
                    text = row[j] if j < len(row) else ""
                    try:
                        v = float(text)
                    except ValueError:
                        raise InputError(f"LOG = {shown}: line {reader.line_num}, column {name}"
                                         f" = {short_repr(text)}: not a number") from None
                    if not math.isfinite(v):
                        raise InputError(f"LOG = {shown}: line {reader.line_num}, column {name}"
                                         f" = {short_repr(text)}: must be finite (NaN/inf "
                                         "found)")
                    data[name].append(v)
                if len(data["time"]) > MAX_ROWS:
                    raise InputError(f"LOG = {shown}: more than {MAX_ROWS} rows; resample "
                                     "the log (a fit simulates every row many times)")
        except UnicodeDecodeError:
            raise InputError(f"LOG = {shown}: is not a UTF-8 text CSV file") from None
        except csv.Error as exc:
            raise InputError(f"LOG = {shown}: not a CSV file ({exc})") from None
    data = {name: np.asarray(v, dtype=float) for name, v in data.items()}
    n = data["time"].size
    if n < MIN_ROWS:
        raise InputError(f"LOG = {shown}: {n} data rows; at least {MIN_ROWS} are needed to "
                         "identify anything (log a longer move or sample faster)")
    t = data["time"]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise InputError(f"LOG = {shown}: time is not strictly increasing at data row {k + 2}"
                         " "
                         f"({t[k]!r} then {t[k + 1]!r})")
    xs = "x_measured" if "x_measured" in cols else "x"
    ths = ("theta_measured" if "theta_measured" in cols else
           "theta" if "theta" in cols else None)
    fs = "force" if "force" in cols else "command"
    command = data["command"] if ("command" in cols and "force" in cols) else None
    return Log(time=t, force=data[fs], x=data[xs], theta=data[ths] if ths else None,
               command=command, sources={"force": fs, "x": xs, "theta": ths})


def check_excitation(log: Log) -> None:
    """Refuse a log that cannot identify the crane (one line saying what is missing).

    * x and theta constant: no motion;
    * the force zero throughout: no input (the masses and friction scale with it);
    * the force constant throughout: one force level moves the trolley at one
      acceleration, ``(F - f_r0)/(M + m)`` early on, so the masses trade against the
      static friction (an unidentifiable direction, not a wide interval);
    * x constant while theta moves: the trolley does not move (braked, or the encoder
      is not connected), so nothing of the trolley can be identified;
    * theta constant while x moves: a moving trolley swings its payload, so a constant
      angle is a sensor that reads nothing (drop the column to fit x alone).
    """
    f_moves = float(np.max(np.abs(log.force))) > 0.0
    x_moves = float(np.ptp(log.x)) > 0.0
    th_moves = log.theta is not None and float(np.ptp(log.theta)) > 0.0
    src = log.sources or {}
    xs, ths, fs = (src.get("x") or "x", src.get("theta") or "theta",
                   src.get("force") or "force")
    if not x_moves and not th_moves:
        raise InputError(f"LOG: {xs}" + (f" and {ths}" if log.theta is not None else "")
                         + " are constant: the log shows no motion, so nothing can be "
                         "identified (log a move with the trolley travelling)")
    if not f_moves:
        raise InputError(f"LOG: {fs} is zero throughout: with no input the masses and "
                         "friction cannot be identified (log a move under a force)")
    if float(np.ptp(log.force)) == 0.0:
        raise InputError(f"LOG: {fs} is constant ({float(log.force[0]):.6g} N) throughout: "
                         "one force level cannot tell the masses from the static friction "
                         "(log a move whose force changes, e.g. a start and a stop)")
    if not x_moves:
        raise InputError(f"LOG: {xs} is constant ({float(log.x[0]):.6g} m) while {ths} "
                         "moves: the trolley does not move, so its mass and friction cannot "
                         "be identified (check the encoder; log a move with the trolley "
                         "travelling)")
    if log.theta is not None and not th_moves:
        raise InputError(f"LOG: {ths} is constant ({float(log.theta[0]):.6g} rad) while "
                         f"{xs} moves: a travelling trolley swings its payload, so the "
                         "angle sensor reads nothing (check it, or drop the column to fit x "
                         "alone)")


def swing_frequency(t: np.ndarray, theta: np.ndarray) -> float | None:
    """Dominant swing frequency [rad/s]: the peak of the Hann-windowed, zero-padded
    spectrum of theta (mean removed) on a uniform grid; None when the log holds less than
    1.5 swing periods at that frequency (too short to tell) or theta is constant.

    A spectral peak, not zero crossings, so that sensor noise (which adds crossings) does
    not bias it."""
    dur = float(t[-1] - t[0])
    n = t.size
    tu = np.linspace(t[0], t[-1], n)
    y = np.interp(tu, t, theta)
    y = y - float(np.mean(y))
    if not np.any(y):
        return None
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft(y * np.hanning(n), nfft))
    freqs = np.fft.rfftfreq(nfft, dur / (n - 1)) * 2.0 * math.pi
    band = freqs > 2.0 * math.pi / dur  # at least one whole cycle in the log
    if not np.any(band):
        return None
    om = float(freqs[band][np.argmax(spec[band])])
    if om * dur < 1.5 * 2.0 * math.pi:
        return None
    return om


@kernel
def simulate_log(t, force, y0, p, substeps, out):
    """The crane under the logged ``force`` held from each ``t[i]`` to ``t[i+1]`` (ZOH),
    from state ``y0``; writes x and theta at every ``t[i]`` into ``out`` (shape (n, 2)).

    ``substeps`` RK4 steps of :func:`antiswing.dynamics.rk4_step_c` per log interval.
    Returns False if the state became non-finite (the rest of ``out`` is NaN).
    """
    c = plant_constants(p)
    x = y0[0]
    v = y0[1]
    q = y0[2]
    w = y0[3]
    out[0, 0] = x
    out[0, 1] = q
    n = t.shape[0]
    for i in range(n - 1):
        h = (t[i + 1] - t[i]) / substeps
        f = force[i]
        for _ in range(substeps):
            x, v, q, w = rk4_step_c(x, v, q, w, f, c, h)
        if not (math.isfinite(x) and math.isfinite(v) and math.isfinite(q)
                and math.isfinite(w)):
            for j in range(i + 1, n):
                out[j, 0] = np.nan
                out[j, 1] = np.nan
            return False
        out[i + 1, 0] = x
        out[i + 1, 1] = q
    return True


def _packed(base, theta_vec) -> np.ndarray:
    p = np.zeros(N_PLANT)
    p[P_g] = base.plant.gravity
    p[P_EPS] = base.friction.smoothing
    for (_, _, _, slot), v in zip(PARAMETERS, theta_vec, strict=False):
        p[slot] = v
    return p


@dataclass
class Identification:
    """The result of :func:`identify` (see :meth:`to_json` for its fields)."""

    names: tuple
    units: tuple
    estimate: np.ndarray
    stderr: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    identified: np.ndarray
    level: float
    residual_rms: dict
    noise_sigma: dict
    n_rows: int
    n_params: int
    initial_guess: dict
    assumptions: list
    fitted: dict
    log: Log
    base: object
    cost_evals: int
    correlation: np.ndarray
    drive: dict | None = None
    substeps: int = 1
    #: the fit at the optimum, for other interval methods: ``jac`` (the Jacobian of the
    #: weighted residuals in the scaled coordinates), ``residuals`` (weighted, x rows then
    #: theta rows), ``scale``, ``blocks`` (row ranges of each channel), ``dof``
    internals: dict | None = None
    interval_method: str = "quantised"
    quantisation: list | None = None

    def value(self, name: str) -> float:
        return float(self.estimate[self.names.index(name)])

    def interval(self, name: str) -> tuple[float, float]:
        i = self.names.index(name)
        return float(self.lower[i]), float(self.upper[i])

    def summary_text(self) -> str:
        """One line per parameter: estimate, interval, unit (and a flag if not identified)."""
        lines = [f"{'parameter':20s} {'estimate':>12s}  {self.level:.0%} interval"]
        for i, name in enumerate(self.names):
            flag = "" if self.identified[i] else "   NOT IDENTIFIED"
            lines.append(f"{name:20s} {self.estimate[i]:12.6g}  [{self.lower[i]:.6g}, "
                         f"{self.upper[i]:.6g}] {self.units[i]}{flag}")
        rms = ", ".join(f"{k} {v:.3g}" for k, v in self.residual_rms.items())
        lines.append(f"residual RMS: {rms} ({self.n_rows} rows)")
        if self.drive is not None:
            d = self.drive
            di = d.get("delay_interval")
            li = d.get("lag_interval")
            lines.append(f"drive (command -> force): delay {d['delay']:.6g} s"
                         + (f" [{di[0]:.6g}, {di[1]:.6g}]" if di else "")
                         + f", lag {d['lag']:.6g} s"
                         + (f" [{li[0]:.6g}, {li[1]:.6g}]" if li else ""))
        return "\n".join(lines)

    def to_json(self) -> dict:
        """Estimates, intervals, residual RMS and assumptions (JSON-ready, no NaN)."""
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        params = {}
        for i, name in enumerate(self.names):
            params[name] = {"estimate": num(self.estimate[i]), "stderr": num(self.stderr[i]),
                            "interval": [num(self.lower[i]), num(self.upper[i])],
                            "unit": self.units[i], "identified": bool(self.identified[i])}
        return {"parameters": params, "level": self.level,
                "interval_method": (
                    "Wald, Gauss-Newton covariance s^2 (J^T J)^-1 at the optimum, normal "
                    "quantile" if self.interval_method == "gauss-newton" else
                    "Wald, sandwich covariance with the quantisation-aware error "
                    "covariance (rounding errors of each channel's count correlated "
                    "through the signal; white noise on top) at the optimum, normal "
                    "quantile"),
                "quantisation": self.quantisation,
                "residual_rms": self.residual_rms, "noise_sigma": self.noise_sigma,
                "rows": self.n_rows, "fitted_parameters": self.n_params,
                "initial_guess": self.initial_guess, "fixed": self.fitted["fixed"],
                "sources": self.log.sources, "substeps": self.substeps,
                "function_evaluations": self.cost_evals,
                "fit_starts": (None if self.internals is None else
                               {"starts": int(self.internals["starts"]),
                                "pass1_lag1": [float(v) for v in self.internals["lag1"]],
                                "pass1_cost": [float(v) for v in self.internals["cost1"]]}),
                "correlation": {"names": list(self.names),
                                "matrix": [[num(v) for v in row] for row in self.correlation]},
                "drive": self.drive, "assumptions": self.assumptions}


#: Harmonics of the rounding error's covariance series (:func:`quantised_covariance`);
#: the rest of its variance (under 1 % of q^2/12) is counted as white.
QUANT_HARMONICS = 64


def grid_step(y: np.ndarray) -> float:
    """The count of a quantised signal [its unit]: the smallest nonzero step between
    rows, if every step is a whole multiple of it (to 1e-6 of a count); else 0 (not
    quantised, or a count too fine to tell from the values)."""
    d = np.abs(np.diff(np.asarray(y, dtype=float)))
    d = d[d > 0.0]
    if d.size == 0:
        return 0.0
    q = float(d.min())
    k = d / q
    if float(np.max(np.abs(k - np.round(k)))) > 1e-6:
        return 0.0
    return q


def quantised_covariance(jac, res, weights, blocks, channels, bread):
    """Sandwich covariance ``B (J^T W Sigma W J) B`` (``B = (J^T W^2 J)^-1``, the scaled
    coordinates of the fit) with a quantisation-aware error covariance ``Sigma``.

    Each channel's error is ``e_t = n_t + r(y_t + n_t)``: white noise ``n_t`` (variance
    ``sigma^2``) and the rounding error ``r`` of a count ``q`` (:func:`grid_step` of the
    logged channel; 0: no rounding), a sawtooth of period ``q`` in the signal ``y``.  With
    the count grid's offset uniform (the log does not say where the counts lie), the
    sawtooth's Fourier series gives, for two rows ``t != s``,
    ``Cov(e_t, e_s) = sum_k a_k^2 q^2/(2 pi^2 k^2) cos(2 pi k (y_t - y_s)/q)``,
    ``a_k = exp(-2 pi^2 k^2 sigma^2/q^2)`` (the noise dithers the rounding: a noise well
    above a count makes it white).  A trolley at rest reads one count for many rows: its
    errors are then fully correlated, which ``s^2 (J^T J)^-1`` counts as independent.  The
    diagonal is the channel's residual variance ``s_c^2`` (per degree of freedom);
    ``sigma^2 = max(s_c^2 - q^2/12, 0)``; ``y`` is the fitted signal.  The series is
    summed to :data:`QUANT_HARMONICS` terms as ``sum_k c_k (J^T C_k)(J^T C_k)^T`` (and
    ``S_k``), ``O(rows x parameters x harmonics)``, no rows x rows matrix.

    Parameters
    ----------
    jac : ndarray
        Jacobian of the weighted residuals (scaled coordinates), rows as ``res``.
    res : ndarray
        Weighted residuals.
    weights : sequence of float
        Each channel's weight (1 / its noise level).
    blocks : list of (int, int)
        Row range of each channel in ``res``.
    channels : list of (ndarray, ndarray)
        Each channel's logged and fitted signal.
    bread : ndarray
        ``(J^T J)^-1`` of ``jac``.

    Returns
    -------
    cov : ndarray
        The covariance, scaled coordinates.
    info : list of dict
        Per channel (in its unit): the count ``q`` (0: none found), the white noise
        ``sigma`` and the residual RMS ``s``.
    """
    n_par = jac.shape[1]
    n_all = res.size
    meat = np.zeros((n_par, n_par))
    info = []
    for (a, b), w, (logged, fit) in zip(blocks, weights, channels, strict=True):
        Jc = jac[a:b]
        rc = res[a:b] / w
        s2 = float(rc @ rc) / max(rc.size - n_par * rc.size / n_all, 1.0)
        q = grid_step(logged)
        diag = s2
        sig2 = s2
        if q > 0.0:
            sig2 = max(s2 - q * q / 12.0, 0.0)
            for k in range(1, QUANT_HARMONICS + 1):
                att2 = math.exp(-4.0 * math.pi ** 2 * k * k * sig2 / (q * q))
                if att2 < 1e-12:
                    break
                ck = q * q * att2 / (2.0 * math.pi ** 2 * k * k)
                ph = (2.0 * math.pi * k / q) * fit
                g1 = Jc.T @ np.cos(ph)
                g2 = Jc.T @ np.sin(ph)
                meat += (w * w * ck) * (np.outer(g1, g1) + np.outer(g2, g2))
                diag -= ck
        meat += (w * w * diag) * (Jc.T @ Jc)
        info.append({"count": q, "white_sigma": math.sqrt(sig2), "rms": math.sqrt(s2)})
    return bread @ meat @ bread, info


#: A fit whose residuals (theta's, else x's) have a lag-1 autocorrelation above this is
#: refitted from other starting points (white measurement noise gives ~1/sqrt(rows)).
RESTART_LAG1 = 0.5


def _lag1(r: np.ndarray) -> float:
    """Lag-1 autocorrelation of ``r`` (0 for a constant)."""
    c = r - r.mean()
    v = float(c @ c)
    return float(c[1:] @ c[:-1]) / v if v > 0.0 else 0.0


def _other_starts(p0: np.ndarray, base, l_from_spectrum: bool) -> list:
    """Further starting points for a fit that stopped in a local minimum: the rope length
    of the swing frequency read as the trolley-free pendulum (``l0 (M+m)/M``), the base
    scenario's, and the masses at twice and half the base's (the swing frequency pins l,
    the masses and friction trade against each other along the force's direction)."""
    M, m = base.plant.trolley_mass, base.plant.payload_mass
    out = []
    q = p0.copy()
    q[0] = p0[0] * (M + m) / M
    out.append(q)
    if l_from_spectrum:
        q = p0.copy()
        q[0] = base.plant.rope_length
        out.append(q)
    for f in (2.0, 0.5):
        q = p0.copy()
        q[1:3] = p0[1:3] * f
        out.append(q)
    return out



def _normal_quantile(level: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + level / 2.0))


#: Interval methods of :func:`identify` (the first is the default).
INTERVALS = ("quantised", "gauss-newton")


def identify(log: Log, base, level: float = 0.95, substeps: int | None = None,
             intervals: str = "quantised", force_log: str = "applied") -> Identification:
    """Fit the crane's parameters to ``log`` (see the module docstring for the method).

    Parameters
    ----------
    log : Log
        From :func:`read_log`.
    base : antiswing.Scenario
        Gives the initial guesses (where the log does not), g and eps (fixed).
    level : float
        Confidence level of the intervals, in (0, 1).
    substeps : int, optional
        RK4 steps per log interval; default ``base.simulation.substeps``.
    intervals : {"quantised", "gauss-newton"}
        The covariance behind the Wald intervals: ``"quantised"`` (default), the sandwich
        with the quantisation-aware error covariance of :func:`quantised_covariance`;
        ``"gauss-newton"``, ``s^2 (J^T J)^-1`` (white errors), kept for comparison
        (docs/IDENTIFY.md gives the coverage of both).
    force_log : {"applied", "sampled"}
        What the ``force`` column is when the log also has ``command`` (see
        :func:`fit_drive`).

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        The log shows no motion or no force (nothing to identify).
    """
    from scipy.optimize import least_squares

    if not 0.0 < level < 1.0:
        raise InputError(f"level = {level!r}: must be in (0, 1)")
    if force_log not in FORCE_LOGS:
        raise InputError(f"force_log = {short_repr(force_log)}: must be one of "
                         f"{', '.join(FORCE_LOGS)}")
    if intervals not in INTERVALS:
        raise InputError(f"intervals = {short_repr(intervals)}: must be one of "
                         f"{', '.join(INTERVALS)}")
    check_excitation(log)
    substeps = int(substeps or base.simulation.substeps)
    t, F, xm, thm = log.time, log.force, log.x, log.theta
    n = t.size
    has_theta = thm is not None
    assumptions = [
        "the logged force is the force on the trolley, held constant from each row to the "
        "next (zero-order hold); a drive lag or delay between the log and the trolley is "
        "not modelled in the plant fit",
        f"the crane is eqs. (1)-(3) with g = {base.plant.gravity:g} m/s^2 (known) and the "
        f"friction smoothing eps = {base.friction.smoothing:g} m/s fixed at the base "
        "scenario's value (eps is not identifiable from a log whose velocity crosses zero "
        "in a few samples)",
        "integration: RK4 steps of antiswing.dynamics per log interval: the base "
        "scenario's substeps, or more where the friction's stiffness needs them (as the "
        "engine's stable_substeps)",
        "measurement errors of x and theta are zero-mean, of constant variance per "
        "channel, and independent between the channels; the fit weights each channel by "
        "the inverse of its residual RMS",
        "the initial state (x0, xdot0, theta0, thetadot0) is fitted with the parameters",
        ("intervals are Wald intervals from the Gauss-Newton covariance s^2 (J^T J)^-1 at "
         "the optimum (white errors)" if intervals == "gauss-newton" else
         "intervals are Wald intervals from a sandwich covariance at the optimum whose "
         "error covariance is quantisation-aware: a channel whose logged values lie on a "
         "grid (a count q, found from the log) has a rounding error that is a sawtooth of "
         "its signal, correlated between rows with nearby signal values (a trolley at rest "
         "reads one count), with the grid's offset taken as uniform; white noise on top "
         "(variance: the residual variance less q^2/12) dithers it")
        + f" (normal quantile, level {level:g}); they assume the model is right and the "
        "fit locally linear",
        "a fit whose residuals are far from white (lag-1 autocorrelation above "
        f"{RESTART_LAG1:g}) is taken for a local minimum and refitted from other starting "
        "points (trolley-free rope length, base rope length, masses x2 and /2); the most "
        "likely fit is kept",
    ]
    if not has_theta:
        assumptions.append("the log has no swing angle: only x is fitted; theta0 and "
                           "thetadot0 are fixed at 0 (hanging at rest)")
    # --- initial guesses -------------------------------------------------------------
    l0 = base.plant.rope_length
    l_source = "base scenario"
    if has_theta:
        om = swing_frequency(t, thm)
        if om is not None and om > 0:
            cand = base.plant.gravity / (om * om)
            # the trolley moves, so the observed frequency lies between sqrt(g/l) (trolley
            # held) and sqrt(g/l (M+m)/M) (trolley free); the held value is the guess
            if 0.05 * l0 <= cand <= 20.0 * l0:
                l0, l_source = cand, "swing frequency (spectral peak of theta)"
    guess = np.array([l0, base.plant.payload_mass, base.plant.trolley_mass,
                      base.friction.static, base.friction.quadratic,
                      base.plant.pivot_damping])
    dt0 = t[min(5, n - 1)] - t[0]
    v0 = (xm[min(5, n - 1)] - xm[0]) / dt0
    y0 = [xm[0], v0]
    if has_theta:
        y0 += [thm[0], (thm[min(5, n - 1)] - thm[0]) / dt0]
    n_phys = len(PARAMETERS)
    p0 = np.concatenate([guess, y0])
    names = tuple(k for k, *_ in PARAMETERS) + tuple(k for k, _ in NUISANCE[:len(y0)])
    units = tuple(u for _, _, u, _ in PARAMETERS) + tuple(u for _, u in NUISANCE[:len(y0)])
    # scales for the optimiser and the finite differences (the problem is badly scaled:
    # kg, N and rad differ by orders of magnitude)
    x_range = max(float(np.ptp(xm)), 1e-6)
    th_range = max(float(np.ptp(thm)), 1e-6) if has_theta else 1.0
    dur = float(t[-1] - t[0])
    scale = np.concatenate([
        np.abs(guess) + np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.01]),
        [x_range, x_range / dur, th_range, th_range / dur][:len(y0)]])
    lo = np.full(p0.size, -np.inf)
    hi = np.full(p0.size, np.inf)
    lo[:3] = 1e-3 * guess[:3]  # l, m, M > 0 (the model divides by them)
    out = np.empty((n, 2))
    y_full = np.zeros(4)
    p_buf = np.zeros(N_PLANT)
    p_buf[P_g] = base.plant.gravity
    p_buf[P_EPS] = base.friction.smoothing
    slots = [s for *_, s in PARAMETERS]

    def model(par):
        p_buf[slots] = par[:n_phys]
        y_full[:len(y0)] = par[n_phys:]
        simulate_log(t, F, y_full, p_buf, sub[0], out)
        return out

    def stable(par):
        # as the engine does: enough RK4 steps per interval for the stiff friction (the
        # count is fixed during a fit, so that the cost stays smooth)
        from .dynamics import stable_substeps

        q = p_buf.copy()
        q[slots] = par[:n_phys]
        q[P_FR0] = max(q[P_FR0], 0.0)
        return stable_substeps(q, max_dt, substeps)

    max_dt = float(np.max(np.diff(t)))
    sub = [stable(p0)]

    def residuals(par, wx, wth):
        o = model(par)
        r = (o[:, 0] - xm) * wx
        if has_theta:
            r = np.concatenate([r, (o[:, 1] - thm) * wth])
        # a diverged trial (NaN) counts as a very bad fit, not a failure
        return np.nan_to_num(r, nan=1e6, posinf=1e6, neginf=-1e6)

    opts = dict(x_scale=scale, bounds=(lo, hi), method="trf", jac="3-point",
                xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200 * p0.size)
    # pass 1: unit-free weights (each channel by its range); then each channel weighted
    # by its noise level (its residual RMS), refitted until the levels settle (a pass 1
    # that stopped short of the optimum overstates them)
    floor_x = 1e-14 * max(float(np.max(np.abs(xm))), x_range)

    def first_pass(start):
        # pass 1: unit-free weights (each channel by its range), the same for every start,
        # so that the starts compare on their cost
        r = least_squares(residuals, start, args=(1.0 / x_range, 1.0 / th_range), **opts)
        lag1 = _lag1(r.fun[n:] if has_theta else r.fun[:n])
        return {"r2": r, "nfev": r.nfev, "lag1": lag1, "cost": float(r.cost)}

    # a fit whose residuals are far from white (lag-1 autocorrelation above
    # RESTART_LAG1; white noise gives |rho_1| ~ 1/sqrt(n)) has stopped in a local minimum
    # or the model misses something: pass 1 again from the other starts, until one is
    # white, and the lowest cost goes on
    fits = [first_pass(p0)]
    for start in _other_starts(p0, base, l_source != "base scenario"):
        if min(fits, key=lambda fr: fr["cost"])["lag1"] <= RESTART_LAG1:
            break
        fits.append(first_pass(start))
    r2 = min(fits, key=lambda fr: fr["cost"])["r2"]
    nfev = sum(fr["nfev"] for fr in fits)
    # then each channel weighted by its noise level (its residual RMS), refitted until
    # the levels settle (a pass 1 that stopped short of the optimum overstates them)
    sx, sth = x_range, th_range
    w_fit = (1.0 / sx, 1.0 / sth)
    passes = 1
    while True:
        o = model(r2.x)
        ex = o[:, 0] - xm
        sx_new = max(float(np.sqrt(np.mean(ex * ex))), floor_x)
        sth_new = sth
        if has_theta:
            eth = o[:, 1] - thm
            sth_new = max(float(np.sqrt(np.mean(eth * eth))), 1e-14 * th_range)
        settled = passes > 1 and abs(sx_new / sx - 1.0) < 0.05 \
            and abs(sth_new / sth - 1.0) < 0.05
        sx, sth = sx_new, sth_new
        need = stable(r2.x)
        if need > sub[0]:  # the estimate is stiffer than the guess: more steps, refit
            sub[0] = need
            settled = False
            passes = min(passes, MAX_PASSES - 1)
        if settled or passes >= MAX_PASSES:
            break
        passes += 1
        w_fit = (1.0 / sx, 1.0 / sth)
        r2 = least_squares(residuals, r2.x, args=w_fit, **opts)
        nfev += r2.nfev
    starts_used = len(fits)
    if not has_theta:
        sth = 1.0
    est = r2.x
    res = r2.fun
    n_res = res.size
    dof = max(n_res - est.size, 1)
    s2 = float(res @ res) / dof
    J = r2.jac
    # covariance in scaled coordinates (better conditioned), then back
    Js = J * scale
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    rank_tol = sv[0] * max(Js.shape) * np.finfo(float).eps if sv.size else 0.0
    ok = sv > rank_tol
    inv = np.where(ok, 1.0 / np.where(ok, sv, 1.0) ** 2, np.inf)
    cov_s = (Vt.T * inv) @ Vt if np.all(ok) else None
    quant_info = None
    z = _normal_quantile(level)
    if cov_s is None:
        se = np.full(est.size, np.inf)
        # directions of a null singular vector are the unidentifiable ones
        null = np.abs(Vt[~ok]).max(axis=0) > 1e-6
        se[~null] = np.sqrt(np.diag(np.linalg.pinv(Js.T @ Js)))[~null] * scale[~null] \
            * math.sqrt(s2)
        corr = np.full((est.size, est.size), np.nan)
    else:
        # the model's final output at the estimate (the blocks below need the fitted signals)
        fitted_now = model(est).copy()
        blocks = [(0, n)] + ([(n, 2 * n)] if has_theta else [])
        chans = [(xm, fitted_now[:, 0])] + ([(thm, fitted_now[:, 1])] if has_theta else [])
        if intervals == "gauss-newton":
            cov_s = cov_s * s2
        else:
            cov_s, quant_info = quantised_covariance(Js, res, np.array(w_fit[:len(blocks)]),
                                                     blocks, chans, cov_s)
        cov = cov_s * np.outer(scale, scale)
        se = np.sqrt(np.diag(cov))
        corr = cov / np.outer(se, se)
    lower = est - z * se
    upper = est + z * se
    # not identified: no finite interval, or one wider than the parameter itself (or,
    # for a parameter near 0, than its scale: the base value + an offset, see ``scale``)
    ident = np.isfinite(se) & (se * z <= UNIDENTIFIED_REL * np.maximum(np.abs(est), scale))
    o = model(est)
    rx = o[:, 0] - xm
    rms = {"x": float(np.sqrt(np.mean(rx * rx)))}
    if has_theta:
        rth = o[:, 1] - thm
        rms["theta"] = float(np.sqrt(np.mean(rth * rth)))
    fixed = {"gravity": base.plant.gravity, "friction.smoothing": base.friction.smoothing}
    if not has_theta:
        fixed.update({"theta0": 0.0, "thetadot0": 0.0})
    drive = (fit_drive(log, level=level, force_log=force_log) if log.command is not None
             else None)
    if drive is not None:
        assumptions.append(
            "drive: the force follows the command through a delay (any value: whole log "
            "intervals plus a fraction) and a first-order lag, the digital drive's exact "
            "step at every node, fitted to the force column read as "
            + ("the force applied over the interval after each row (a delay's fraction "
               "of a row cannot be seen in such a log; its interval spans that row); the "
               "plant fit holds each row's force over its whole interval, which a "
               "fractional delay splits" if force_log == "applied" else
               "the force measured at each row's instant; the plant fit holds each row's "
               "sampled force over the interval after it (the drive moves within it)"))
    return Identification(
        names=names, units=units, estimate=est, stderr=se, lower=lower, upper=upper,
        identified=ident, level=level, residual_rms=rms,
        noise_sigma={"x": sx, **({"theta": sth} if has_theta else {})},
        n_rows=n, n_params=est.size,
        initial_guess={"rope_length": l0, "rope_length_from": l_source,
                       **{k: float(v) for k, v in zip(names[1:n_phys], guess[1:],
                                                      strict=True)}},
        assumptions=assumptions, fitted={"fixed": fixed}, log=log, base=base,
        cost_evals=int(nfev), correlation=corr, drive=drive, substeps=int(sub[0]),
        interval_method=intervals,
        quantisation=None if quant_info is None else
        [{"channel": c, **qi} for c, qi in zip(("x", "theta"), quant_info, strict=False)],
        internals={"jac": Js, "residuals": res, "scale": scale, "dof": dof,
                   "weights": np.array(w_fit), "fitted": o.copy(), "starts": starts_used,
                   "lag1": [fr["lag1"] for fr in fits], "cost1": [fr["cost"] for fr in fits],
                   "blocks": [(0, n)] + ([(n, 2 * n)] if has_theta else [])})


@kernel
def drive_response(u, t, k, frac, dg, f0, instant, out):
    """Logged force of :mod:`antiswing.digital`'s drive under the command ``u``, on the
    log's instants ``t``, for a delay of ``k`` rows plus ``frac`` [s] and the lag in
    ``dg`` (``dg[DG_LAG]``, packed by :func:`_drive_dg`).

    Row ``i`` holds the command issued at row ``i`` (``u[i]``; 0 before the log starts).
    The drive is updated at every node, as the engine does with one substep: the interval
    after row ``i`` is one segment when ``frac == 0`` (the command ``u[i-k]`` over all of
    it), else two, split where the delayed command changes: ``frac`` under ``u[i-k-1]``,
    then the rest under ``u[i-k]``.  Over each segment the drive moves by
    :func:`antiswing.digital.drive_step` (the exact first-order step, which is also the
    continuous lag's response at the segment's end).  ``out[i]`` is

    * ``instant = False`` (``simulate``'s CSV): the force applied over the first segment
      after ``t_i``, which is the drive's state at that segment's end;
    * ``instant = True`` (a force sensor sampled at ``t_i``): the drive's state at ``t_i``.

    ``out[0] = f0``.  An applied log's last row is written by the engine after no step
    (:func:`fit_drive` leaves it out).
    """
    n = t.shape[0]
    f = f0
    out[0] = f0
    for i in range(n - 1):
        h = t[i + 1] - t[i]
        ua = u[i - k - 1] if i >= k + 1 else 0.0  # the command before the change
        ub = u[i - k] if i >= k else 0.0  # the command after it
        if instant:  # the state at t_{i+1}
            if frac > 0.0:
                f = drive_step(f, ua, min(frac, h), dg)
            f = drive_step(f, ub, max(h - frac, 0.0), dg)
        elif frac > 0.0:
            # the rest of row i's interval under ub, then row i+1's first segment, under
            # ub too: one step over h, whatever the fraction
            f = drive_step(f, ub, max(h - frac, 0.0), dg)
            f = drive_step(f, ub, min(frac, h), dg)
        else:  # row i+1's interval under its own delayed command
            h1 = t[i + 2] - t[i + 1] if i + 2 < n else h
            f = drive_step(f, u[i + 1 - k] if i + 1 >= k else 0.0, h1, dg)
        out[i + 1] = f


def _drive_dg(tau: float) -> np.ndarray:
    """The packed digital array of a drive with lag ``tau`` [s] and no limit or slew."""
    from .digital import DG_FMAX, DG_LAG, DG_SLEW, N_DIGITAL

    dg = np.zeros(N_DIGITAL)
    dg[DG_FMAX] = np.inf
    dg[DG_SLEW] = np.inf
    dg[DG_LAG] = tau
    return dg


#: Points of the delay profile per log interval (then refined by ``least_squares``).
DELAY_GRID = 16


#: How a log's ``force`` column relates to the drive (``identify --force-log``).
FORCE_LOGS = ("applied", "sampled")


def fit_drive(log: Log, max_delay_rows: int = 50, level: float = 0.95,
              force_log: str = "applied") -> dict:
    """Delay (any value, not only whole log rows) and first-order lag of the drive, from
    the logged ``command`` to ``force`` (the model: :func:`drive_response`).

    1. Whole-row delays ``k = 0..max_delay_rows``: the lag fitted by ``least_squares`` for
       each, the best ``k`` kept.
    2. The delay's profile likelihood on a grid of :data:`DELAY_GRID` points per log
       interval over the intervals beside that ``k`` (the lag refitted at each point;
       the residuals taken as Gaussian of unknown variance, so the profile deviance is
       ``n log(RSS(D) / RSS_min)``), refined by a joint ``least_squares`` fit of the
       fraction and the lag in the best cell.  The model is smooth in the delay inside
       each cell ``(kh, (k+1)h]`` and jumps at whole rows (the logged force is that of the
       first segment after a sampling instant, which changes command there), so the
       interval is the profile-likelihood interval (``{D: deviance <= chi2_1(level)}``,
       its ends found by bisection), not a Wald interval.
    3. The lag's interval: Wald, from the joint Jacobian of (fraction, lag) at the optimum
       (the whole-row Jacobian when the delay is whole rows).

    ``force_log`` says what the ``force`` column is (:func:`drive_response`):
    ``"applied"``, the force applied over the interval after each row, as ``simulate``
    writes it; ``"sampled"``, a force measured at each row's instant.  **In an
    "applied" log the fraction of the delay cannot be seen**: the force written for row
    ``i`` is the drive's state at ``t_i + frac``, and a first-order drive sampled at the
    command's own change instants gives the same sequence whatever the fraction (the
    sequence of a delay in ``(k h, (k+1) h]`` is that of ``k + 1`` whole rows).  The
    profile is then flat over that cell and the interval says so (it spans the cell); the
    estimate is the cell's whole-row end.  A sampled log sees the fraction (the force at
    ``t_i`` integrates two commands over the interval before it).  Without a lag the
    force is the delayed command row by row in both: the delay is known to one interval.
    A log whose command and force agree has no drive dynamics.
    """
    from scipy.optimize import brentq, least_squares
    from scipy.stats import chi2

    if force_log not in FORCE_LOGS:
        raise InputError(f"force_log = {short_repr(force_log)}: must be one of "
                         f"{', '.join(FORCE_LOGS)}")
    instant = force_log == "sampled"
    u, f, t = log.command, log.force, log.time
    scale = max(float(np.max(np.abs(f))), float(np.max(np.abs(u))), 1e-300)
    dt = float(np.median(np.diff(t)))
    h_min = float(np.min(np.diff(t)))
    if float(np.max(np.abs(u - f))) <= 1e-12 * scale:
        return {"delay": 0.0, "delay_rows": 0, "delay_interval": [0.0, 0.0], "lag": 0.0,
                "lag_interval": [0.0, 0.0],
                "note": "command and force agree: no drive delay or lag in the log"}
    out = np.empty_like(f)
    n = t.size - 1  # residuals: every row but the last
    k_max = min(max_delay_rows, t.size // 4)

    def resid_at(k, frac, tau, f0):
        drive_response(u, t, k, frac, _drive_dg(tau), f0, instant, out)
        # an applied log's last row is left out: its force is written after no interval
        return out[1:] - f[1:] if instant else out[:-1] - f[:-1]

    lsq = dict(xtol=1e-15, ftol=1e-15, gtol=1e-15)
    f_sc = max(scale, 1e-12)

    def fit_tau(k, frac, tau0, f00):
        # the lag and the force at the first row (a nuisance: the logged first value is
        # as noisy as the rest) for a given delay
        r = least_squares(lambda p: resid_at(k, frac, p[0], p[1]), [tau0, f00],
                          bounds=([0.0, -np.inf], [10.0, np.inf]), x_scale=[dt, f_sc], **lsq)
        return float(r.fun @ r.fun), r

    def cell(D):
        # D in (k h, (k+1) h] is k whole rows plus a fraction in (0, h]; D = 0 is no delay
        if D <= 0.0:
            return 0, 0.0
        k = int(math.ceil(D / dt - 1e-12)) - 1
        return k, D - k * dt

    # 1. whole rows (the first row's force at its logged value: a cheap scan)
    best = None
    for k in range(0, k_max + 1):
        r = least_squares(lambda p, k=k: resid_at(k, 0.0, p[0], f[0]), [2.0 * dt],
                          bounds=([0.0], [10.0]), x_scale=[dt], **lsq)
        cost = float(r.fun @ r.fun)
        if best is None or cost < best[0]:
            best = (cost, k, float(r.x[0]))
    _, k_w, tau_w = best
    # 2. the profile over the cells beside k_w, (k_w - 1, k_w] and (k_w, k_w + 1] rows,
    # on a grid whose points include the whole rows (a cell's right end)
    prof = {}

    def profile(D, start=None):
        if D not in prof:
            k, frac = cell(D)
            prof[D] = fit_tau(k, frac, *(start or (tau_w, f[0])))
        return prof[D][0]

    d_lo = max(k_w - 1, 0) * dt
    d_hi = min(k_w + 1, k_max) * dt
    grid = np.linspace(d_lo, d_hi, DELAY_GRID * max(int(round((d_hi - d_lo) / dt)), 1) + 1)
    for D in grid:
        profile(float(D))
    D_hat = min(prof, key=lambda D: prof[D][0])
    cost, r_hat = prof[D_hat]
    cols = ("lag", "f0")
    # refine: the fraction, the lag and f0 jointly, inside the best grid point's cell
    k_c, frac_c = cell(D_hat)
    if not instant and frac_c > 0.0:
        # an applied log's model is the same over the whole cell: report its whole-row end
        D_hat = (k_c + 1) * dt
        profile(D_hat)
        cost, r_hat = prof[D_hat]
    elif frac_c > 0.0:
        hi_frac = min(dt, h_min)
        r2 = least_squares(lambda p: resid_at(k_c, p[0], p[1], p[2]),
                           [min(frac_c, hi_frac), *r_hat.x],
                           bounds=([1e-12 * dt, 0.0, -np.inf], [hi_frac, 10.0, np.inf]),
                           x_scale=[dt, dt, f_sc], **lsq)
        c2 = float(r2.fun @ r2.fun)
        # the grid point wins ties (a whole row is a cell's right end, bit for bit, and
        # a fit stops a rounding error short of a bound)
        if c2 < cost - 1e-9 * cost - (1e-13 * scale) ** 2 * n:
            D_hat, cost, r_hat, cols = k_c * dt + float(r2.x[0]), c2, r2, ("frac", *cols)
            prof[D_hat] = (cost, r_hat)
    tau = float(r_hat.x[cols.index("lag")])
    # the residuals' round-off floor: a noiseless log's profile is flat where the model is
    # exact to round-off, not ruled out by the ratio of two round-off errors
    floor = (1e-13 * scale) ** 2 * n
    crit = float(chi2.ppf(level, 1))

    def deviance(D):
        return n * math.log((profile(D) + floor) / (cost + floor)) - crit

    # the interval's ends: walking out from the estimate on the grid's step (further
    # cells if needed) to the first point whose deviance exceeds chi2_1(level), then
    # bisection between it and the last point inside
    def end(direction):
        step = dt / DELAY_GRID
        inside = D_hat
        for _ in range(DELAY_GRID * (k_max + 1)):
            D = round((inside + direction * step) / step) * step
            if D < 0.0 or D > k_max * dt * (1.0 + 1e-12):
                return min(max(D, 0.0), k_max * dt)
            if deviance(D) > 0.0:
                a_, b_ = sorted((inside, D))
                try:
                    return float(brentq(deviance, a_, b_, xtol=1e-9 * dt))
                except ValueError:
                    return D
            inside = D
        return inside

    lo_d, hi_d = end(-1.0), end(+1.0)
    s2 = cost / max(n - len(cols), 1)
    J = r_hat.jac
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        v = cov[cols.index("lag"), cols.index("lag")]
        se = math.sqrt(v) if v >= 0 else math.inf
    except np.linalg.LinAlgError:
        se = math.inf
    z = _normal_quantile(level)
    k_hat, frac_hat = cell(D_hat)
    return {"delay": D_hat, "delay_rows": D_hat / dt, "delay_interval": [lo_d, hi_d],
            "lag": tau,
            "lag_interval": [tau - z * se, tau + z * se] if math.isfinite(se) else None,
            "residual_rms": math.sqrt(cost / n), "force_log": force_log,
            "note": "delay: whole log intervals plus a fraction, profile-likelihood "
                    f"interval (level {level:g}); lag: Wald interval; the model is the "
                    "digital drive's exact first-order step at every node (one substep)"
                    + ("; an applied-force log cannot show the fraction of the delay: "
                       "the interval spans the log interval it lies in"
                       if not instant else "")}


# --- outputs --------------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v).__name__)


def _toml(data: dict, prefix: str = "") -> list[str]:
    lines = []
    tables = []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, (list, tuple)) and v and all(isinstance(x, dict) for x in v):
            tables.append((k, v))
        elif isinstance(v, (list, tuple)) and not v:
            continue
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables:
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            sub = _toml(v, name + ".")
            lines += ["", f"[{name}]", *sub]
        else:
            for item in v:
                lines += ["", f"[[{name}]]", *_toml(item, name + ".")]
    return lines


def identified_scenario(ident: Identification):
    """The base scenario (a dict) with the estimates, clipped to the valid ranges
    (f_r0 >= 0, k_r <= 0, d >= 0), in ``[plant]``, ``[friction]`` and the nominal
    ``[model]`` the controllers see, and the intervals as the guard's plant ranges
    (``[guard]`` trolley_mass, payload_mass, rope_length, pivot_damping_max; the guard
    stays off unless the base scenario has it on); everything else is the base
    scenario's."""
    data = ident.base.to_dict()
    data["name"] = f"{ident.base.name}-identified"
    data["description"] = f"identified from a log by antiswing identify (base {ident.base.name})"
    for key, skey, _, _ in PARAMETERS:
        v = ident.value(key)
        if key == "friction_static" or key == "pivot_damping":
            v = max(v, 0.0)
        if key == "friction_quadratic":
            v = min(v, 0.0)
        sec, k = skey.split(".")
        data[sec][k] = v
        # the controllers' nominal model is the identified crane too (eps stays)
        mkey = {"plant.trolley_mass": "trolley_mass", "plant.payload_mass": "payload_mass",
                "plant.rope_length": "rope_length", "plant.pivot_damping": "pivot_damping"}
        if skey in mkey:
            data.setdefault("model", {})[mkey[skey]] = v
    # the guard's plant ranges: the intervals of the identified parameters (a parameter
    # not identified keeps the base scenario's range)
    guard = data.setdefault("guard", {})
    for key in ("trolley_mass", "payload_mass", "rope_length"):
        i = ident.names.index(key)
        lo, hi = float(ident.lower[i]), float(ident.upper[i])
        if ident.identified[i] and math.isfinite(lo) and math.isfinite(hi) and lo > 0:
            guard[key] = [lo, hi]
    i = ident.names.index("pivot_damping")
    if ident.identified[i] and math.isfinite(float(ident.upper[i])):
        guard["pivot_damping_max"] = max(float(ident.upper[i]), 0.0)
    return data


def write_outputs(ident: Identification, folder: Path) -> None:
    """``identified.toml``, ``identify.json`` and ``residuals.png`` into ``folder``."""
    import json

    from .io import atomic_write_text
    from .scenario import scenario_from_dict

    data = identified_scenario(ident)
    scenario_from_dict(data)  # the written scenario loads (validated before writing)
    head = ["# Written by antiswing identify: the base scenario with the identified plant.",
            f"# Ranges ({ident.level:.0%} confidence intervals) for campaigns and the guard,",
            "# as `antiswing campaign --vary` arguments (clipped to the valid ranges):"]
    for i, (key, skey, unit, _) in enumerate(PARAMETERS):
        lo, hi = float(ident.lower[i]), float(ident.upper[i])
        if key in ("rope_length", "payload_mass", "trolley_mass"):
            lo = max(lo, 1e-9)
        if key in ("friction_static", "pivot_damping"):
            lo, hi = max(lo, 0.0), max(hi, 0.0)
        if key == "friction_quadratic":
            lo, hi = min(lo, 0.0), min(hi, 0.0)
        if not ident.identified[i] or not (math.isfinite(lo) and math.isfinite(hi)):
            head.append(f"#   {skey}: not identified from this log (interval "
                        f"[{lo:.6g}, {hi:.6g}] {unit})")
        elif hi > lo:
            head.append(f"#   --vary {skey}={lo:.6g}:{hi:.6g}   # [{unit}]")
        else:
            head.append(f"#   {skey} = {lo:.6g} (interval collapsed at its bound) [{unit}]")
    text = "\n".join(head + _toml(data)) + "\n"
    atomic_write_text(folder / "identified.toml", text)
    atomic_write_text(folder / "identify.json",
                      json.dumps(ident.to_json(), indent=2, allow_nan=False) + "\n")
    plot_residuals(ident, folder / "residuals.png")


def fitted_signals(ident: Identification) -> np.ndarray:
    """x and theta of the fitted model at the log's instants, shape (n, 2)."""
    log = ident.log
    n_phys = len(PARAMETERS)
    p = _packed(ident.base, ident.estimate[:n_phys])
    y0 = np.zeros(4)
    y0[:ident.estimate.size - n_phys] = ident.estimate[n_phys:]
    out = np.empty((log.time.size, 2))
    simulate_log(log.time, log.force, y0, p,
                 ident.substeps, out)
    return out


def plot_residuals(ident: Identification, path) -> None:
    """Fit and residuals of x (and theta) against time, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = ident.log
    fit = fitted_signals(ident)
    rows = 2 if log.theta is not None else 1
    fig, ax = plt.subplots(2, rows, figsize=(5.5 * rows, 6), squeeze=False, sharex=True)
    chans = [("x", log.x, fit[:, 0], "m")]
    if log.theta is not None:
        chans.append(("theta", log.theta, fit[:, 1], "rad"))
    for j, (name, meas, model, unit) in enumerate(chans):
        a = ax[0, j]
        a.plot(log.time, meas, ".", ms=2, label=f"log ({log.sources[name]})")
        a.plot(log.time, model, "-", lw=1, label="fitted model")
        a.set_ylabel(f"{name} [{unit}]")
        a.legend(fontsize=8)
        r = ax[1, j]
        r.plot(log.time, meas - model, ".", ms=2)
        r.set_ylabel(f"{name} residual [{unit}]")
        r.set_xlabel("time [s]")
        r.set_title(f"RMS {ident.residual_rms[name]:.3g} {unit}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(log_path, scenario="exp1", out=None, overwrite: bool = False,
        level: float = 0.95, force_log: str = "applied") -> Identification:
    """``antiswing identify``: validate everything, fit, write ``out`` (if given).

    Nothing is written when the inputs are refused (the target is checked first, the
    outputs are staged beside it and moved into place at the end).
    """
    from .outdir import StagedDir, check_target
    from .scenario import load_scenario

    target = check_target(out, "--out", owned=OUTPUTS, overwrite=overwrite) \
        if out is not None else None
    base = load_scenario(scenario)
    log = read_log(log_path)
    check_excitation(log)
    if target is None:
        return identify(log, base, level=level, force_log=force_log)
    with StagedDir(target, "--out", owned=OUTPUTS, overwrite=overwrite) as stage:
        ident = identify(log, base, level=level, force_log=force_log)
        write_outputs(ident, stage.path)
        stage.commit()
    return ident
