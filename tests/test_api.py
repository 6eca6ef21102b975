"""Bad input at the library level (types, sizes, ranges, Python controllers) and an API
that cannot be silently misused (one rail, one target, one nominal model; public helpers)."""

from __future__ import annotations

import inspect
import math
import pydoc
import re
import signal
from contextlib import contextmanager

import numpy as np
import pytest
from pydantic import ValidationError

import antiswing as asw
from antiswing import (
    ActiveController,
    AdaptiveController,
    Controller,
    Disturbance,
    FrictionParams,
    InitialParams,
    InputError,
    ModelParams,
    PDController,
    PlantParams,
    RailParams,
    SimulationSettings,
    SMCController,
    simulate,
)
from antiswing.errors import MAX_ECHO, short_repr
from antiswing.params import MAX_STEPS, initial_state
from antiswing.scenario import load_scenario, parse_value

SHORT = SimulationSettings(t_final=0.5)
NO_FRICTION = FrictionParams(static=0.0, quadratic=0.0)


@contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) if the block runs longer than ``seconds``."""
    def fail(*_):
        raise AssertionError(f"did not finish within {seconds} s")
    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def one_line(exc_info) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg
    return msg


# ----------------------------------------------------------------------------------------
# Input types
# ----------------------------------------------------------------------------------------

def test_toml_boolean_is_not_a_number(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[plant]\npayload_mass = true\n")
    with pytest.raises(InputError) as ei:
        load_scenario(f)
    assert one_line(ei) == "plant.payload_mass = True: must be a number, not bool"
    with pytest.raises(InputError, match=r"^plant.payload_mass = '2': must be a number, not "
                                         r"str$"):
        load_scenario("exp1", {"plant.payload_mass": "2"})
    with pytest.raises(ValidationError):
        PlantParams(payload_mass=True)
    # integers are numbers: 2 kg is 2.0 kg
    assert load_scenario("exp1", {"plant.payload_mass": 2}).plant.payload_mass == 2.0
    # inside a list of numbers too
    with pytest.raises(InputError, match="controller.adaptive.gamma = .*must be a list of "
                                         "numbers; True is a bool"):
        load_scenario("exp1", {"controller.adaptive.gamma": [0.5, 0.5, 0.5, 0.5, 0.2, True]})


@pytest.mark.parametrize("value", ["yes", 1, 0.0, "true"])
def test_boolean_fields_are_strict(value):
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {"guard.enabled": value, "guard.force_limit": 50.0})
    assert one_line(ei) == (f"guard.enabled = {value!r}: must be true or false, not "
                            f"{type(value).__name__}")
    assert load_scenario("exp1", {"guard.enabled": True, "guard.force_limit": 50.0}) \
        .guard.enabled is True


def test_a_5000_digit_integer_is_one_line(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[plant]\npayload_mass = " + "7" * 5000 + "\n")
    with pytest.raises(InputError) as ei:
        load_scenario(f)
    msg = one_line(ei)
    assert msg == f"scenario file '{f}': a number has too many digits to be read (at most 4300)"
    with pytest.raises(InputError) as ei:
        parse_value("7" * 5000)
    assert len(one_line(ei)) < 200 and "too many digits" in str(ei.value)
    # a large integer that Python can read is refused by the range check, echoed short
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {"plant.payload_mass": 10**4000})
    assert one_line(ei) == ("plant.payload_mass = <an integer of about 4001 digits>: must be "
                            "a valid number")


def test_echoed_values_are_capped():
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {"controller.adaptive.gamma": [0.5] * 200_000})
    msg = one_line(ei)
    assert msg == ("controller.adaptive.gamma = [0.5, 0.5, 0.5, 0.5, ... (200000 entries)]: "
                   "must have exactly 6 entries, got 200000")
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {"controller.kind": "x" * 100_000})
    assert len(one_line(ei)) < 400
    assert len(short_repr("y" * 10**6)) <= MAX_ECHO + 30


def test_disturbance_time_range():
    with pytest.raises(InputError) as ei:
        load_scenario("exp2-case3", {"disturbance": [{"time": 1e300, "swing_deg": 2.0}]})
    assert one_line(ei) == ("disturbance[0].time = 1e+300: must be less than or equal to "
                            "100000")
    with pytest.raises(InputError, match=r"^disturbance\[0\].time = 1e\+300"):
        simulate(PDController(), disturbances=[{"time": 1e300, "swing_deg": 2.0}])
    # inside the stated range but after the horizon: no effect at all
    late = simulate(PDController(), settings=SHORT,
                    disturbances=[Disturbance(time=1e4, swing_deg=5.0)])
    none = simulate(PDController(), settings=SHORT)
    assert late.metrics == none.metrics


def test_control_period_longer_than_horizon_is_refused():
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {"simulation.t_final": 0.5, "simulation.control_period": 1.0})
    assert one_line(ei) == ("simulation.control_period = 1 s: must be <= simulation.t_final "
                            "= 0.5 s")


def test_step_count_is_capped_at_construction():
    with pytest.raises(ValidationError, match=r"= 1e\+14 RK4 steps, more than the limit of "
                                              r"1e\+09; use a shorter t_final"):
        SimulationSettings(t_final=1e5, control_period=1e-9)
    with pytest.raises(InputError, match=r"^simulation: t_final / control_period \* substeps "
                                         r"= 15 / 1e-06 \* 1000 = 1\.5e\+10 RK4 steps"):
        load_scenario("exp1", {"simulation.control_period": 1e-6,
                               "simulation.substeps": 1000})
    # exactly at the cap is allowed (and never run here); one substep more is not
    assert SimulationSettings(t_final=1e5, control_period=1e-4).n_periods == MAX_STEPS
    with pytest.raises(ValidationError):
        SimulationSettings(t_final=1e5, control_period=1e-4, substeps=2)


@pytest.mark.parametrize("text,why", [
    ("1\nsimulation.t_final = 1", "must be on one line"),
    ('"""multi\nline"""', "must be on one line"),
    ("3\r", "must be on one line"),
    ("{a = 1}", "a table is not a value"),
    ("{}", "a table is not a value"),
])
def test_set_value_is_one_line_and_not_a_table(text, why):
    with pytest.raises(InputError) as ei:
        parse_value(text)
    assert why in one_line(ei)
    # an array of inline tables is a value (the [[disturbance]] list)
    assert parse_value('[{time = 1.0, swing_deg = 2.0}]') == [{"time": 1.0, "swing_deg": 2.0}]


def test_cli_set_table_is_exit_2_one_line(capsys):
    from antiswing.cli import main

    code = main(["simulate", "exp1", "--t-final", "1", "--set", "plant={payload_mass = 3}"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "a table is not a value" in err


# ----------------------------------------------------------------------------------------
# Python API errors
# ----------------------------------------------------------------------------------------

def test_dicts_are_accepted_validated_as_the_models():
    a = simulate(PDController(), plant={"payload_mass": 2.0}, friction={"static": 1.0},
                 settings={"t_final": 0.5}, initial={"swing_deg": 3.0},
                 disturbances=[{"time": 0.2, "swing_deg": 1.0}])
    b = simulate(PDController(), plant=PlantParams(payload_mass=2.0),
                 friction=FrictionParams(static=1.0), settings=SimulationSettings(t_final=0.5),
                 initial=InitialParams(swing_deg=3.0),
                 disturbances=[Disturbance(time=0.2, swing_deg=1.0)])
    assert a.metrics == b.metrics
    np.testing.assert_array_equal(a.state, b.state)


@pytest.mark.parametrize("kw,msg", [
    ({"plant": {"payload_mass": "x"}}, "plant.payload_mass = 'x': must be a number, not str"),
    ({"plant": {"mass": 1.0}}, "unknown key 'plant.mass' (allowed: trolley_mass, "
                               "payload_mass, rope_length, gravity, pivot_damping)"),
    ({"plant": [7.0, 1.0]}, "simulate(plant=...): must be a PlantParams or a dict of its "
                            "fields, not list [7.0, 1.0]"),
    ({"rail": 0.6}, "simulate(rail=...): must be a RailParams or a dict of its fields, not "
                    "float 0.6"),
    ({"settings": {"t_final": -1}}, "settings.t_final = -1: must be greater than 0"),
    ({"disturbances": 3}, "simulate(disturbances=...): must be a list of Disturbance (or "
                          "dicts), not int 3"),
    ({"disturbances": [{"time": 1.0}]}, "disturbance[0].swing_deg: Field required"),
])
def test_bad_arguments_name_themselves(kw, msg):
    with pytest.raises(InputError) as ei:
        simulate(PDController(), **kw)
    assert one_line(ei) == msg


def test_controller_must_be_an_instance():
    with pytest.raises(InputError) as ei:
        simulate(PDController)
    assert one_line(ei) == "simulate(controller=PDController): pass an instance, e.g. " \
                           "PDController()"
    with pytest.raises(InputError, match=r"^simulate\(controller=...\): must be a Controller"):
        simulate("pd")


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


class _NaNRate(Controller):
    """A PD law whose (unused) internal state has a NaN rate."""

    def initial_internal(self):
        return np.zeros(1)

    def law(self, t, state, internal):
        return -10.0 * (state[0] - 0.3) - 20.0 * state[1], np.array([math.nan])


class _NaNRateLater(_NaNRate):
    def law(self, t, state, internal):
        F, _ = super().law(t, state, internal)
        return F, np.array([math.nan if t >= 0.25 else 1.0])


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
@pytest.mark.parametrize("ctrl,msg", [
    (_NoneLaw(), "controller 'custom' (_NoneLaw).law returned None: it must return (force "
                 "[N], internal rate dz/dt with 0 entries)"),
    (_StringForce(), "controller 'custom' (_StringForce).law returned the force '12': it must "
                     "be a number [N]"),
    (_LongRate(), "controller 'custom' (_LongRate).law returned the internal rate "
                  "array([0., 0., 0.]): it must be 2 numbers, one per entry of "
                  "initial_internal()"),
])
def test_python_law_output_is_checked(ctrl, msg, mode):
    with deadline(60), pytest.raises(InputError) as ei:
        simulate(ctrl, settings={"t_final": 0.5, "mode": mode})
    assert one_line(ei) == msg


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_nan_internal_rate_ends_diverged(mode):
    with deadline(60):
        r = simulate(_NaNRate(), settings={"t_final": 0.5, "mode": mode})
    assert r.status == "diverged"
    assert r.message == "diverged at t = 0 s: non-finite internal rate dz/dt of the controller"
    # nothing non-finite is ever reported as a result
    assert np.all(np.isfinite(r.info["internal_final"]))
    with deadline(60):
        r = simulate(_NaNRateLater(), settings={"t_final": 0.5, "mode": mode})
    assert r.status == "diverged" and "non-finite internal rate" in r.message
    t_stop = float(r.message.split("t = ")[1].split(" s")[0])
    assert np.all(np.isfinite(r.state)) and np.all(np.isfinite(r.info["internal_final"]))
    if mode == "sampled":
        # the instant k T = 0.25 s whose rate is NaN is the last row (its force was finite)
        assert t_stop == r.time[-1] == 0.25
        assert r.info["internal_final"][0] == pytest.approx(0.25, abs=1e-12)  # 250 T * 1
    else:
        # the solver stage that met the NaN; every accepted point lies before the onset
        assert r.time[-1] < 0.25 <= t_stop < 0.5


class _BadInternal(Controller):
    def initial_internal(self):
        return [[1.0, 2.0]]

    def __init__(self):  # skip the base constructor, which would reject it itself
        self.internal = np.zeros(0)

    def law(self, t, state, internal):
        return 0.0, np.zeros(2)


class _ShortTelemetry(Controller):
    telemetry_names = ("a", "b")

    def law(self, t, state, internal):
        return 0.0, ()

    def telemetry(self, t, state, internal, plant):
        return np.zeros(1)


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_python_controller_internal_and_telemetry_are_checked(mode):
    with pytest.raises(InputError) as ei:
        simulate(_BadInternal(), settings={"t_final": 0.5, "mode": mode})
    assert one_line(ei) == ("controller 'custom' (_BadInternal).initial_internal() returned "
                            "[[1.0, 2.0]]: it must be a 1-d array of numbers (empty for a "
                            "static law)")
    with pytest.raises(InputError) as ei:
        simulate(_ShortTelemetry(), settings={"t_final": 0.5, "mode": mode})
    assert one_line(ei) == ("controller 'custom' (_ShortTelemetry).telemetry returned "
                            "array([0.]): it must be 2 numbers, one per entry of "
                            "telemetry_names")


# ----------------------------------------------------------------------------------------
# One source of truth: rail, target, nominal model
# ----------------------------------------------------------------------------------------

def _slowest_decay(k_p: float, k_d: float, plant: PlantParams) -> float:
    """Slowest decay rate [1/s] of PD on the frictionless crane linearised at rest."""
    M, m, l, g = plant.trolley_mass, plant.payload_mass, plant.rope_length, plant.gravity
    A = np.array([[0, 1, 0, 0],
                  [-k_p / M, -k_d / M, m * g / M, 0],
                  [0, 0, 0, 1],
                  [k_p / (M * l), k_d / (M * l), -(M + m) * g / (M * l), 0]])
    return float(-np.linalg.eigvals(A).real.max())


def test_the_controller_takes_the_simulation_rail():
    rail = RailParams(distance=0.4, limit=0.302)
    ctrl = PDController(k_p=30)
    T = 60.0
    r = simulate(ctrl, rail=rail, friction=NO_FRICTION, settings={"t_final": T})
    assert r.x[0] == -0.2
    # the closed loop decays at least like exp(-sigma t) from a 0.4 m step; 10x for the
    # modal amplitudes.  The controller's own default target (0.3 m) would leave 0.1 m.
    sigma = _slowest_decay(30.0, 20.0, PlantParams())
    assert sigma > 0.1
    assert abs(r.metrics["final_error"]) < 10 * 0.4 * math.exp(-sigma * T)
    # the controller object is not modified
    assert ctrl.rail == RailParams() and not ctrl.rail_given


def test_a_contradicting_rail_or_model_is_an_error():
    with pytest.raises(InputError) as ei:
        simulate(PDController(k_p=30, rail=RailParams(distance=0.5)),
                 rail=RailParams(distance=0.4))
    assert one_line(ei) == (
        "the pd controller was built with rail = RailParams(distance=0.5, limit=0.302) but "
        "the simulation has rail = RailParams(distance=0.4, limit=0.302): give the rail once "
        "(to simulate, or to the controller)")
    with pytest.raises(InputError, match="the smc controller was built with model = "
                                         r"ModelParams\(.*payload_mass=2.0"):
        simulate(SMCController(model=ModelParams(payload_mass=2.0)),
                 model=ModelParams(payload_mass=1.0))
    # the same rail twice is fine, and a rail given only to the controller is the run's
    rail = RailParams(distance=0.4)
    a = simulate(PDController(rail=rail), rail=RailParams(distance=0.4), settings=SHORT)
    b = simulate(PDController(rail=rail), settings=SHORT)
    assert a.rail == b.rail == rail and a.metrics == b.metrics


def test_the_nominal_model_defaults_to_the_plant():
    plant = PlantParams(payload_mass=2.0)
    a = simulate(SMCController(), plant=plant, settings=SHORT)
    b = simulate(SMCController(model=ModelParams(payload_mass=2.0)), plant=plant,
                 settings=SHORT)
    np.testing.assert_array_equal(a.force, b.force)
    # an explicit nominal model different from the plant is kept (robustness studies)
    c = simulate(SMCController(model=ModelParams()), plant=plant, settings=SHORT)
    assert not np.array_equal(a.force, c.force)


def test_scenario_hands_its_rail_to_a_user_controller():
    sc = load_scenario("exp1", {"rail.distance": 0.4, "simulation.t_final": 1.0})
    r = sc.simulate(controller=PDController())
    assert r.rail.target == 0.2 and r.x[0] == -0.2
    with pytest.raises(InputError, match="the pd controller was built with rail"):
        sc.simulate(controller=PDController(rail=RailParams()))


# ----------------------------------------------------------------------------------------
# Initial position/velocity and target
# ----------------------------------------------------------------------------------------

def test_initial_position_velocity_and_target():
    sc = load_scenario("exp1", {"initial.position": -0.1, "initial.velocity": 0.05,
                                "rail.target": 0.125, "simulation.t_final": 60.0,
                                "friction.static": 0.0, "friction.quadratic": 0.0})
    np.testing.assert_array_equal(initial_state(sc.rail, sc.initial), [-0.1, 0.05, 0.0, 0.0])
    r = sc.simulate("pd")
    assert (r.x[0], r.state[0, 1]) == (-0.1, 0.05)
    assert r.rail.target == 0.125
    # the metrics measure the error from the set target; the PD arrives there
    assert abs(r.metrics["final_error"]) < 1e-4
    assert r.metrics["lower_margin"] == pytest.approx(0.302 - 0.1, abs=1e-12)
    # the defaults are the old start and target, exactly
    d = load_scenario("exp1")
    assert d.rail.target == 0.5 * d.rail.distance
    assert initial_state(d.rail, d.initial)[0] == -0.5 * d.rail.distance
    # ... and a scenario that sets none of the new keys dumps exactly as before (campaign
    # manifests and --resume compare these dicts)
    assert set(d.to_dict()["initial"]) == {"swing_deg", "swing_rate_deg_s"}
    assert set(d.to_dict()["rail"]) == {"distance", "limit", "hard_stop"}
    # the new keys survive a dump and reload, and the target does not follow the distance
    s2 = sc.with_overrides({"rail.distance": 0.5})
    assert (s2.rail.target, s2.initial.position, s2.initial.velocity) == (0.125, -0.1, 0.05)


@pytest.mark.parametrize("key,value,msg", [
    ("initial.position", 0.302, "initial.position = 0.302: must satisfy |position| < "
                                "rail.limit = 0.302"),
    ("initial.position", -1.0, "initial.position = -1: must satisfy |position| < rail.limit "
                               "= 0.302"),
    ("rail.target", 0.35, "rail.target = 0.35: must satisfy |target| < rail.limit = 0.302"),
])
def test_start_and_target_inside_the_rail(key, value, msg):
    with pytest.raises(InputError) as ei:
        load_scenario("exp1", {key: value})
    assert one_line(ei) == msg
    with pytest.raises(InputError):
        simulate(PDController(), **({"initial": {"position": value}} if key.startswith("init")
                                    else {"rail": {"target": value}}))


def test_campaign_varies_the_start(tmp_path):
    pytest.importorskip("pyarrow")
    c = asw.run_campaign("exp1", n=4, out=tmp_path / "c", controllers="pd",
                     vary={"initial.position": (-0.25, -0.05)}, overrides={
                         "simulation.t_final": 0.5}, figures=False)
    df = c.to_pandas()
    assert len(df) == 4 and list(df["controller"]) == ["pd"] * 4
    x0 = df["initial.position"].to_numpy()
    assert np.all((x0 >= -0.25) & (x0 < -0.05)) and len(set(x0)) == 4
    # the lower margin is no longer pinned by the start: chi + min x, min x <= x(0)
    assert np.all(df["lower_margin"].to_numpy() <= 0.302 + x0 + 1e-12)
    assert len(set(df["lower_margin"])) == 4
    assert df.attrs["units"]["initial.position"] == "m"
    from antiswing.api_campaign import _key_unit

    assert (_key_unit("rail.target"), _key_unit("initial.velocity")) == ("m", "m/s")
    assert df.attrs["units"]["final_error"] == "m"
    # a row is the run `simulate` gives for its scenario (same numbers, bit for bit)
    row = df.iloc[2]
    r = load_scenario("exp1", {"simulation.t_final": 0.5, "initial.position": float(row[
        "initial.position"]), "simulation.seed": int(row["seed"])}).simulate("pd")
    assert r.metrics["final_error"] == row["final_error"]
    assert c.violation_rate("pd") == 0.0
    with pytest.raises(InputError, match="'adaptive' is not in this campaign"):
        c.violation_rate("adaptive")


# ----------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------

def test_public_names_resolve_and_are_documented():
    for name in asw.__all__:
        assert getattr(asw, name) is not None, name
    for name in ("simulate_scenario", "plot", "run_campaign", "load_scenario"):
        assert name in asw.__all__
        doc = getattr(asw, name).__doc__
        assert "Parameters" in doc and "Examples" in doc or name == "load_scenario"
    assert "overrides" in asw.simulate_scenario.__doc__
    assert "--set" in asw.simulate_scenario.__doc__


def test_simulate_scenario_overrides():
    r = asw.simulate_scenario("exp1", "pd", overrides={"simulation.t_final": 0.5,
                                                      "plant.payload_mass": 2.0})
    assert r.scenario.plant.payload_mass == 2.0 and r.time[-1] == 0.5
    with pytest.raises(InputError, match="unknown key 'plant.mass'"):
        asw.simulate_scenario("exp1", overrides={"plant.mass": 1.0})


@pytest.mark.parametrize("bad,msg", [
    ([("plant.payload_mass", 2.0)], "overrides = [('plant.payload_mass', 2.0)]: must be a "
                                    "dict of dotted keys"),
    ({1: 2}, "overrides key 1: must be a dotted key"),
    ({"plant.": 1}, "overrides key 'plant.': must be a dotted key"),
])
def test_bad_overrides_are_one_line(bad, msg):
    with pytest.raises(InputError) as ei:
        asw.simulate_scenario("exp1", overrides=bad)
    assert one_line(ei).startswith(msg)


@pytest.mark.parametrize("cls", [PDController, AdaptiveController, ActiveController,
                                 SMCController])
def test_controller_gains_are_in_the_signature_and_help(cls):
    sig = inspect.signature(cls)
    params = sig.parameters
    assert not any(p.kind is p.VAR_KEYWORD for p in params.values())
    fields = cls.gains_model.model_fields
    for name, f in fields.items():
        assert name in params, name
        assert params[name].default == f.default, name  # one set of defaults
        assert f"{name} :" in cls.__doc__, name  # numpydoc Parameters entry
    assert list(params)[-3:] == ["model", "rail", "gains"]
    text = pydoc.render_doc(cls, renderer=pydoc.plaintext)
    first = next(iter(fields))
    assert re.search(rf"\({first}: '[^']+' = {re.escape(repr(fields[first].default))},",
                     text), text[:400]
    # keyword gains build the same law as the gains model
    g = cls.gains_model()
    assert np.array_equal(cls(**{first: fields[first].default}).packed, cls(gains=g).packed)
    with pytest.raises(InputError, match=rf"^unknown key 'controller.{cls.name}.nope'"):
        cls(nope=1.0)


def test_keyword_gain_overrides_gains_model():
    from antiswing.controllers import PDGains

    c = PDController(k_p=30.0, gains=PDGains(k_p=5.0, k_d=3.0))
    assert (c.gains.k_p, c.gains.k_d) == (30.0, 3.0)


def test_to_pandas_units_and_attrs():
    r = simulate(AdaptiveController(), settings=SHORT)
    df = r.to_pandas()
    assert list(df.columns[:6]) == ["time [s]", "x [m]", "xdot [m/s]", "theta [rad]",
                                    "thetadot [rad/s]", "force [N]"]
    assert "omega_hat_mg [N]" in df.columns and "lyapunov [J]" in df.columns
    np.testing.assert_array_equal(df["x [m]"].to_numpy(), r.x)
    np.testing.assert_array_equal(df["time [s]"].to_numpy(), r.time)
    assert df.attrs["metrics"] == r.metrics and df.attrs["status"] == "ok"
    assert df.attrs["rail"]["target"] == 0.3 and df.attrs["units"]["theta"] == "rad"
    with pytest.raises(InputError, match="no recorded trajectory"):
        simulate(PDController(), settings=SHORT, record=False).to_pandas()


def test_plot_overlays_with_labels(tmp_path):
    a = simulate(PDController(), settings=SHORT)
    b = simulate(AdaptiveController(), settings=SHORT)
    path = tmp_path / "o.png"
    fig = asw.plot([a, b], labels=["pd run", "adaptive run"], path=path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax_x = fig.axes[0]
    assert [t.get_text() for t in ax_x.get_legend().get_texts()] == ["pd run", "adaptive run"]
    # the target line x_f is in the main position panel, and says so
    assert any(np.all(np.asarray(ln.get_ydata(), dtype=float) == 0.3) for ln in ax_x.lines)
    assert any("target $x_f$ = 0.3 m" in t.get_text() for t in ax_x.texts)
    with pytest.raises(InputError, match="labels must be one string per result"):
        asw.plot([a, b], labels=["one"])
    c = simulate(PDController(), rail=RailParams(distance=0.4), settings=SHORT)
    with pytest.raises(InputError, match=r"results\[1\] has rail limit 0.302 m and target "
                                         "0.2 m"):
        asw.plot([a, c])
    import matplotlib.pyplot as plt

    plt.close("all")


# ----------------------------------------------------------------------------------------
# Bounded time and memory of one run
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_a_recording_too_large_is_refused_before_allocation(mode):
    with deadline(30), pytest.raises(InputError) as ei:
        simulate(PDController(), settings={"t_final": 1e5, "mode": mode})
    # one limit for every path (engine.check_record_size): 5,000,000 recorded points
    assert re.fullmatch(
        r"simulation\.t_final / simulation\.control_period = 100,000,000 periods: recording "
        r"100,000,001 points needs [0-9.]+ GiB \(limit 5,000,000 points\); shorten "
        r"simulation\.t_final, use a coarser simulation\.control_period, or keep the metrics "
        r"only \(--json without --out; record=False\)", one_line(ei))


def test_continuous_nan_derivative_at_start_ends_diverged():
    # m = 1e308 kg: m g overflows, the very first derivative is NaN; the solver's first step
    # size would be NaN and its step loop would never end
    with deadline(120):
        r = simulate(AdaptiveController(), plant={"payload_mass": 1e308},
                     settings={"t_final": 0.2, "mode": "continuous"})
    assert r.status == "diverged"
    assert r.message == ("diverged at t = 0 s: non-finite state derivative (the model "
                         "overflows at these values)")


def test_continuous_step_cap(monkeypatch):
    from antiswing import engine

    monkeypatch.setattr(engine, "max_solver_steps", lambda settings: 5)
    r = simulate(AdaptiveController(), settings={"t_final": 15.0, "mode": "continuous"},
                 record=False)
    assert r.status == "solver_failed" and r.info["solver_steps"] == 5
    assert "s: 5 solver steps and not done (the closed loop is stiff" in r.message
    # the real cap is far above what a normal run needs
    monkeypatch.undo()
    normal = simulate(AdaptiveController(), settings={"t_final": 15.0, "mode": "continuous"},
                      record=False)
    assert normal.status == "ok"
    assert normal.info["solver_steps"] * 50 < engine.max_solver_steps(
        SimulationSettings(t_final=15.0))
