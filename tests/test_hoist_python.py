"""Python controllers on the hoisting crane: the digital loop's external mode
(:func:`antiswing.loop.run_crane` with ``ew``), driven from Python by
:func:`antiswing.hoist_run._python_hoist_loop`.

The strongest pin that the external mode is the same loop: a Python controller that only
calls a compiled law's ``law`` gives that compiled law's run bit for bit (states, forces,
hoist channels, digital channels, metrics), in the ideal loop and with every digital effect
and the guard; and the rope-length hook (``set_rope_length``) receives exactly the
encoder's reading the telemetry records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from antiswing import Controller, simulate
from antiswing.errors import InputError
from antiswing.scenario import load_scenario

#: Every trolley effect, the hoist's encoder (1 mm counts) and drive lag, and the guard.
EFFECTS = {
    "drive.force_limit": 40.0, "drive.lag": 0.004, "drive.slew_rate": 3000.0,
    "drive.delay": 0.0025, "sensors.encoder_resolution": 1e-5,
    "sensors.angle_noise_deg": 0.05, "sensors.velocity_filter": 0.005,
    "sensors.delay": 0.002, "timing.jitter": 0.0004, "simulation.seed": 3,
    "hoist.encoder_resolution": 1e-3, "hoist.drive_lag": 0.01, "hoist.drive_delay": 0.0015,
    "hoist.drive_slew_rate": 5000.0, "guard.enabled": True,
}


class Wrap(Controller):
    """A Python controller whose law is a compiled controller's ``law``; it records every
    rope length the hoist hands it."""

    name = "wrap"

    def __init__(self, inner) -> None:
        self.inner = inner
        self.ropes: list[float] = []
        super().__init__()

    def initial_internal(self):
        return self.inner.initial_internal()

    def set_rope_length(self, l):
        self.ropes.append(l)

    def law(self, t, state, internal):
        return self.inner.law(t, state, internal)


@pytest.mark.parametrize("kind", ["pd", "adaptive"])
@pytest.mark.parametrize("effects", [False, True], ids=["ideal", "digital+guard"])
def test_python_wrapper_of_a_compiled_law_equals_the_compiled_run(kind, effects):
    """transport-lower (rope 0.4 -> 0.9 m): the wrapper of the compiled law (an internal
    state included: the adaptive law's) equals the compiled run bit for bit, every
    telemetry channel of the compiled run included; the hook got the encoder's reading at
    every instant (with 1 mm counts: not the true rope)."""
    scn = load_scenario("transport-lower", {"simulation.t_final": 3.0,
                                            **(EFFECTS if effects else {})})
    a = scn.simulate(kind)
    w = Wrap(scn.make_controller(kind))
    b = scn.simulate(controller=w)
    assert a.status == b.status == "ok"
    assert np.array_equal(a.time, b.time)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.force, b.force)
    assert a.metrics == b.metrics
    assert np.array_equal(a.info["internal_final"], b.info["internal_final"])
    hoist = ("rope_length", "rope_rate", "hoist_force", "rope_tension")
    assert set(hoist) <= set(a.telemetry)
    for name, col in a.telemetry.items():
        if name in w.inner.telemetry_names:
            continue  # the wrapper does not declare the inner law's telemetry
        assert np.array_equal(b.telemetry[name], col, equal_nan=True), name
    # the rope-length hook: one call per instant, the measured rope
    ropes = np.array(w.ropes)
    assert ropes.shape == a.time.shape
    measured = b.telemetry.get("rope_length_measured", b.telemetry["rope_length"])
    assert np.array_equal(ropes, measured)
    assert ropes[-1] > 0.85  # the rope did move
    if effects:
        assert "rope_length_measured" in a.telemetry
        err = np.abs(ropes - b.telemetry["rope_length"])
        assert err.max() <= 0.5e-3 + 1e-12 and err.max() > 1e-5  # a 1 mm encoder


def test_locked_hoist_python_controller_is_the_fixed_rope_run():
    """With the hoist locked the crane is the fixed-rope one: a Python controller's run
    equals its fixed-rope run bit for bit, and the hook is never called."""
    over = {"simulation.t_final": 2.0, "hoist.locked": True}
    scn = load_scenario("transport-lower", over)
    w = Wrap(scn.make_controller("pd"))
    a = scn.simulate(controller=w)
    data = scn.to_dict()
    del data["hoist"]
    from antiswing.scenario import scenario_from_dict

    b = scenario_from_dict(data).simulate(controller=Wrap(scn.make_controller("pd")))
    assert a.status == b.status == "ok"
    assert np.array_equal(a.state, b.state) and np.array_equal(a.force, b.force)
    assert a.metrics == b.metrics
    assert w.ropes == []


@pytest.mark.parametrize("kind", ["mpc", "cbf:pd"])
def test_python_baselines_run_on_the_hoisting_crane(kind):
    """The linear MPC and the CBF filter on transport-lower: the run completes, the rail
    holds (|x| < chi at every row and integration node), the rope is lowered and the
    trolley moves towards the target.  (Neither arrives within the 15 s: with the default
    weights the MPC's and the PD's forces barely exceed the 4.4 N Coulomb friction, as on
    the fixed rope, where exp1's MPC ends 0.42 m short too.)"""
    scn = load_scenario("transport-lower")
    r = scn.simulate(kind)
    assert r.status == "ok", r.message
    chi = scn.rail.limit
    assert np.max(np.abs(r.state[:, 0])) < chi
    assert r.metrics["violated"] is False
    assert r.telemetry["rope_length"][-1] > 0.85
    assert r.state[-1, 0] - r.state[0, 0] > 0.1
    assert r.metrics["max_abs_theta_deg"] < 5.0


class _NoneLaw(Controller):
    def law(self, t, state, internal):
        return None


class _StringForce(Controller):
    def law(self, t, state, internal):
        return "12", np.zeros(0)


class _LongRate(Controller):
    def initial_internal(self):
        return np.zeros(2)

    def law(self, t, state, internal):
        return -10.0 * (state[0] - 0.3) - 20.0 * state[1], np.zeros(3)


@pytest.mark.parametrize("ctrl", [_NoneLaw(), _StringForce(), _LongRate()],
                         ids=["none", "string", "long-rate"])
def test_bad_python_law_is_the_fixed_ropes_one_line_error(ctrl):
    """A bad return of a Python law on the hoisting crane is the fixed rope's InputError,
    word for word (one line)."""
    with pytest.raises(InputError) as fixed:
        simulate(ctrl, settings={"t_final": 0.5})
    with pytest.raises(InputError) as hoist:
        load_scenario("transport-lower", {"simulation.t_final": 0.5}).simulate(
            controller=ctrl)
    assert str(hoist.value) == str(fixed.value)
    assert "\n" not in str(hoist.value) and "returned" in str(hoist.value)


class _NaNRateLater(Controller):
    def initial_internal(self):
        return np.zeros(1)

    def law(self, t, state, internal):
        return (-10.0 * (state[0] - 0.3) - 20.0 * state[1],
                np.array([math.nan if t >= 0.25 else 1.0]))


class _NaNForceLater(Controller):
    def law(self, t, state, internal):
        return (math.nan if t >= 0.25 else -10.0 * (state[0] - 0.3)), np.zeros(0)


@pytest.mark.parametrize("kind", ["pd", "adaptive"])
def test_python_controller_in_continuous_mode_is_the_compiled_run(kind):
    """Continuous mode on the moving rope: the law called from Python inside the ODE, the
    plant's part the compiled kernel (hoist_plant_rhs).  The wrapper of a compiled law
    computes the same derivative bit for bit, so the solver takes the same steps: the run
    equals the compiled one bit for bit (state, force, hoist channels, metrics, the
    adaptive law's internal state); the hook got the solver's rope lengths, inside the
    range the rope covered."""
    scn = load_scenario("transport-lower", {"simulation.mode": "continuous",
                                            "simulation.t_final": 3.0})
    a = scn.simulate(kind)
    w = Wrap(scn.make_controller(kind))
    b = scn.simulate(controller=w)
    assert a.status == b.status == "ok" and b.mode == "continuous"
    assert np.array_equal(a.time, b.time) and np.array_equal(a.state, b.state)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    assert np.array_equal(a.info["internal_final"], b.info["internal_final"])
    for name in ("rope_length", "rope_rate", "hoist_force", "rope_tension"):
        assert np.array_equal(a.telemetry[name], b.telemetry[name]), name
    rope = a.telemetry["rope_length"]
    assert rope[-1] - rope[0] > 0.3  # the rope moved
    assert len(w.ropes) > len(rope) and min(w.ropes) >= rope.min() - 1e-9
    assert max(w.ropes) <= rope.max() + 0.01  # solver stages may look a step ahead


@pytest.mark.parametrize("law, word", [(_NaNForceLater, "force"), (_NaNRateLater, "rate")])
def test_python_controller_in_continuous_mode_diverges_on_a_nan(law, word):
    """A law whose force (internal rate) turns NaN at 0.25 s: the continuous hoisting run
    ends ``diverged`` at that time (not ``solver_failed``, as the fixed-rope continuous
    mode), its rows finite and before it, the status one line naming what went NaN."""
    scn = load_scenario("transport-lower", {"simulation.mode": "continuous",
                                            "simulation.t_final": 1.0})
    r = scn.simulate(controller=law())
    assert r.status == "diverged", r.message
    assert word in r.message and "0.25" in r.message and "\n" not in r.message
    assert r.time[-1] < 0.25 and np.all(np.isfinite(r.force))


def test_non_finite_rate_and_force_end_the_run_as_on_the_fixed_rope():
    """A NaN internal rate at t = 0.25 s ends the run there (its row kept, the estimate the
    last finite one: 250 T * 1); a NaN force ends it with no row for that instant."""
    scn = load_scenario("transport-lower", {"simulation.t_final": 0.5})
    r = scn.simulate(controller=_NaNRateLater())
    assert r.status == "diverged" and "non-finite internal rate" in r.message
    assert r.time[-1] == 0.25 and "t = 0.25 s" in r.message
    assert r.info["internal_final"][0] == pytest.approx(0.25, abs=1e-12)
    assert np.all(np.isfinite(r.state))
    r = scn.simulate(controller=_NaNForceLater())
    assert r.status == "diverged" and "force" in r.message
    assert r.time[-1] == pytest.approx(0.249, abs=1e-12)
    assert np.all(np.isfinite(r.force))


def test_mpc_rebuilds_its_model_at_the_measured_rope():
    """transport-lower: the linear MPC re-linearises at the rope the hoist measures (the
    model it ends with is exactly the one a fresh MPC builds at that length, and that
    length is one the hoist reported), its runs restart from the nominal model (a second
    run of the same instance is bit-identical), and with ``measured_rope = false`` it keeps
    the nominal model and its forces differ."""
    from antiswing.controllers.mpc import LinearMPCController

    scn = load_scenario("transport-lower", {"simulation.t_final": 4.0})
    ctrl = scn.make_controller("mpc")
    a = scn.simulate(controller=ctrl)
    tol = ctrl.gains.rope_tolerance
    # 0.5 m lowered at 0.25 m/s, solves every 50 ms: a rebuild at nearly every solve
    assert ctrl.rebuilds >= 0.5 / (0.25 * 0.05) * 0.8
    assert ctrl._l_built in set(a.telemetry["rope_length"].tolist())
    assert abs(ctrl._l_built - a.telemetry["rope_length"][-1]) <= tol + 1e-9
    fresh = LinearMPCController(scn.model_params.model_copy(
        update={"rope_length": ctrl._l_built}), scn.rail)
    assert np.array_equal(fresh.A, ctrl.A) and np.array_equal(fresh.B, ctrl.B)
    assert np.array_equal(fresh._F, ctrl._F)
    b = scn.simulate(controller=ctrl)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    nominal = scn.make_controller("mpc").__class__(
        scn.model_params, scn.rail, measured_rope=False)
    c = scn.simulate(controller=nominal)
    assert c.status == "ok" and nominal.rebuilds == 0
    assert np.array_equal(nominal.A, LinearMPCController(scn.model_params, scn.rail).A)
    assert not np.array_equal(a.force, c.force)


def test_mpc_on_the_fixed_rope_never_rebuilds():
    """exp1 (no hoist): nothing calls the hook, the model stays the nominal one."""
    scn = load_scenario("exp1", {"simulation.t_final": 1.0})
    ctrl = scn.make_controller("mpc")
    r = scn.simulate(controller=ctrl)
    assert r.status == "ok"
    assert ctrl.rope_measured is None and ctrl.rebuilds == 0
    assert ctrl._l_built == scn.model_params.rope_length


def test_nmpc_predicts_with_the_measured_rope():
    """transport-lower: the nonlinear MPC's rope length is a parameter of its NLP; after a
    run it holds the hoist's last reading, a second run of the same instance is
    bit-identical (the run restarts at the nominal rope), with ``measured_rope = false``
    it keeps the nominal rope and its forces differ, and on the fixed rope it keeps the
    model's rope."""
    pytest.importorskip("casadi")
    scn = load_scenario("transport-lower", {"simulation.t_final": 2.0})
    ctrl = scn.make_controller("nmpc")
    a = scn.simulate(controller=ctrl)
    assert a.status == "ok"
    rope = a.telemetry["rope_length"]
    assert rope[-1] - rope[0] > 0.2  # the rope really moved
    assert ctrl.rope_length in set(rope.tolist())
    b = scn.simulate(controller=ctrl)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    frozen = load_scenario("transport-lower", {"simulation.t_final": 2.0,
                                               "controller.nmpc.measured_rope": False})
    fctrl = frozen.make_controller("nmpc")
    c = frozen.simulate(controller=fctrl)
    assert c.status == "ok" and fctrl.rope_length == scn.model_params.rope_length
    assert not np.array_equal(a.force, c.force)
    fixed = load_scenario("exp1", {"simulation.t_final": 0.5})
    xctrl = fixed.make_controller("nmpc")
    fixed.simulate(controller=xctrl)
    assert xctrl.rope_length == fixed.model_params.rope_length


def test_nmpc_parametric_model_is_the_kernel_at_every_rope():
    """The NLP's rope parameter: acc(y, F, l) equals dynamics.accelerations of the nominal
    plant with rope l, to rounding, for ropes 0.2-3 m."""
    pytest.importorskip("casadi")
    import casadi as ca

    import antiswing as asw
    from antiswing.controllers.cbf import pack_nominal
    from antiswing.controllers.nmpc import symbolic_accelerations
    from antiswing.dynamics import accelerations

    rng = np.random.default_rng(7)
    model = asw.ModelParams(trolley_mass=7.0, payload_mass=1.5, rope_length=0.8,
                            gravity=9.8, pivot_damping=0.1)
    acc = symbolic_accelerations(model, ca.SX.sym("l"))
    for _ in range(300):
        rope = rng.uniform(0.2, 3.0)
        y = rng.uniform([-1, -3, -1.4, -5], [1, 3, 1.4, 5])
        F = rng.uniform(-100, 100)
        got = np.array(acc(y, F, rope), dtype=float).ravel()
        p = pack_nominal(model.model_copy(update={"rope_length": rope}))
        want = np.array(accelerations(*y, F, p))
        assert np.all(np.abs(got - want) <= 1e-12 * (1.0 + np.abs(want))), (rope, y, F)


def test_nmpc_moving_rope_model_is_the_hoisting_plant_at_zero_rope_acceleration():
    """The NMPC's prediction with the rope as a state (l' = v, l'' = 0:
    ``symbolic_accelerations(model, l, v)``) against the hoisting plant's own kernel, an
    independent derivation ((H4)-(H6) by Lagrange, not the fixed plant plus a term): at
    300 random states, ropes and rates, under the hoist force that makes l'' = 0 (affine
    in F_l: two evaluations give it), hoist_accelerations_c's xddot and thetaddot equal the
    model's to 1e-11 relative (floor 1 m/s^2 / rad/s^2; the kernel's l'' there is
    ~1e-14, rounding).  With v = 0 the model is the fixed plant's exactly."""
    ca = pytest.importorskip("casadi")

    import antiswing as asw
    from antiswing.controllers.cbf import pack_nominal
    from antiswing.controllers.nmpc import symbolic_accelerations
    from antiswing.hoist import HoistParams, hoist_accelerations_c, hoist_constants, pack_hoist
    from antiswing.params import P_l

    rng = np.random.default_rng(11)
    model = asw.ModelParams(trolley_mass=7.0, payload_mass=1.5, rope_length=0.8,
                            gravity=9.8, pivot_damping=0.1)
    acc = symbolic_accelerations(model, ca.SX.sym("l"), ca.SX.sym("v"))
    fixed = symbolic_accelerations(model, ca.SX.sym("l"))
    ph = pack_hoist(HoistParams(present=True, min_length=0.1, max_length=4.0))
    for _ in range(300):
        rope, v = rng.uniform(0.2, 3.0), rng.uniform(-1.0, 1.0)
        y = rng.uniform([-1, -3, -1.4, -5], [1, 3, 1.4, 5])
        F = rng.uniform(-100, 100)
        p = np.array(pack_nominal(model))
        p[P_l] = rope
        c = hoist_constants(p, ph)
        ldd0 = hoist_accelerations_c(*y, rope, v, F, 0.0, c)[2]
        ldd1 = hoist_accelerations_c(*y, rope, v, F, 1.0, c)[2]
        xdd, thdd, ldd = hoist_accelerations_c(*y, rope, v, F, -ldd0 / (ldd1 - ldd0), c)
        assert abs(ldd) < 1e-9, ldd
        got = np.array(acc(y, F, rope, v), dtype=float).ravel()
        want = np.array([xdd, thdd])
        assert np.all(np.abs(got - want) <= 1e-11 * (1.0 + np.abs(want))), (rope, v, y, F)
        at_rest = np.array(acc(y, F, rope, 0.0), dtype=float).ravel()
        assert np.array_equal(at_rest, np.array(fixed(y, F, rope), dtype=float).ravel())


def test_nmpc_rope_rate_is_the_encoders_between_solves():
    """On transport-lower the NMPC's rope rate is the encoder's readings' difference
    between two solves over their time (the reference's cruise, 0.25 m/s, by the middle
    of the lowering), 0 before the second solve and with ``rope_rate = false``; on the
    fixed rope it stays 0."""
    scn = load_scenario("transport-lower", {"simulation.t_final": 1.5})
    ctrl = scn.make_controller("nmpc")
    rates = []
    solve = ctrl._solve

    def spy(y0):
        rates.append((ctrl._rope_at_solve, ctrl.rope_rate))
        solve(y0)

    ctrl._solve = spy
    assert scn.simulate(controller=ctrl).status == "ok"
    assert rates[0][1] == 0.0
    (t1, l1), v1 = rates[20]  # t = 1.0 s: cruising at 0.25 m/s since 0.25 s
    (t0, l0), _ = rates[19]
    assert v1 == (l1 - l0) / (t1 - t0)
    assert v1 == pytest.approx(0.25, abs=0.01)
    off = load_scenario("transport-lower", {"simulation.t_final": 0.3,
                                            "controller.nmpc.rope_rate": False})
    c_off = off.make_controller("nmpc")
    off.simulate(controller=c_off)
    assert c_off.rope_rate == 0.0 and c_off.rope_length > 0.4
    fixed = load_scenario("exp1", {"simulation.t_final": 0.3})
    c_fix = fixed.make_controller("nmpc")
    fixed.simulate(controller=c_fix)
    assert c_fix.rope_rate == 0.0


def test_cbf_hands_the_measured_rope_to_its_inner_controller():
    """``cbf:X`` on the hoist: the filter passes the hook on to its inner controller, which
    receives the encoder's reading at every instant."""
    from antiswing.controllers.cbf import CBFSafetyFilter

    scn = load_scenario("transport-lower", {"simulation.t_final": 1.0,
                                            "hoist.encoder_resolution": 1e-3})
    inner = Wrap(scn.make_controller("pd"))
    r = scn.simulate(controller=CBFSafetyFilter(inner, scn.model_params, scn.rail))
    assert r.status == "ok"
    assert np.array_equal(np.array(inner.ropes), r.telemetry["rope_length_measured"])


@pytest.mark.parametrize("over", [
    {"drive.delay": 0.0015, "drive.lag": 0.01, "simulation.substeps": 3},
    {"hoist.drive_delay": 0.0015, "hoist.drive_lag": 0.01},
], ids=["trolley-drive", "hoist-drive"])
def test_python_wrapper_stops_where_the_compiled_run_stops(over):
    """A run driven into the hard stop (40 N open loop, the rope moving; drive delays put
    events between grid points): the Python wrapper's run stops at the same point, with the
    same stop row, message and metrics as the compiled open-loop run."""
    scn = load_scenario("transport-lower", {
        "controller.kind": "open-loop", "open_loop": [{"time": 0.0, "force": 40.0}],
        "simulation.t_final": 3.0, **over})
    a = scn.simulate()
    b = scn.simulate(controller=Wrap(scn.make_controller("open-loop")))
    assert a.status == b.status == "diverged" and a.message == b.message
    assert "hard stop" in a.message
    assert np.array_equal(a.time, b.time) and np.array_equal(a.state, b.state)
    assert np.array_equal(a.force, b.force) and a.metrics == b.metrics
    for name, col in a.telemetry.items():
        assert np.array_equal(b.telemetry[name], col, equal_nan=True), name
    # without a record (a campaign's run): the compiled run's metrics, codes and message
    c = scn.simulate(controller=Wrap(scn.make_controller("open-loop")), record=False)
    d = scn.simulate(record=False)
    assert c.metrics == d.metrics == a.metrics and c.message == d.message == a.message
    assert c.info["reason"] == d.info["reason"] and c.info["instants"] == d.info["instants"]


def test_hoisting_campaign_runs_a_python_controller_as_its_single_run(tmp_path):
    """A hoisting campaign with the MPC (a Python controller: one run at a time, in a
    worker) beside PD (the batch kernel): each MPC row equals its single run's metrics."""
    from antiswing.campaign import build_spec, run_campaign

    spec = build_spec("transport-lower", n=2, vary=["plant.payload_mass=0.5:3"],
                      t_final=1.0, seed=2, controllers=("mpc", "pd"))
    rows = run_campaign(spec, tmp_path / "c", progress=False, figures=False).table.to_pylist()
    mpc_rows = [r for r in rows if r["controller"].startswith("mpc")]
    assert len(rows) == 4 and len(mpc_rows) == 2
    for row in mpc_rows:
        single = load_scenario("transport-lower", {
            "simulation.t_final": 1.0, "plant.payload_mass": row["plant.payload_mass"],
            "simulation.seed": row["seed"]}).simulate("mpc", record=False)
        assert single.status == "ok"
        assert row["max_abs_theta_deg"] == single.metrics["max_abs_theta_deg"]
        assert row["final_error"] == single.metrics["final_error"]
