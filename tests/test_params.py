"""Validation of the parameter models (params.py) and of the InputError they turn into."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from antiswing.errors import InputError
from antiswing.params import (
    N_PLANT,
    P_EPS,
    P_FR0,
    P_KR,
    P_M,
    Disturbance,
    FrictionParams,
    InitialParams,
    ModelParams,
    P_d,
    P_g,
    P_l,
    P_m,
    PlantParams,
    RailParams,
    SimulationSettings,
    build,
    initial_state,
    pack_plant,
)

NONFINITE = [float("nan"), float("inf"), float("-inf")]

# Every float field, written out (not introspected) so that a field that loses its
# validation, or a model that gains a float field, is noticed (see the completeness test).
FLOAT_FIELDS = {
    PlantParams: ["trolley_mass", "payload_mass", "rope_length", "gravity", "pivot_damping"],
    FrictionParams: ["static", "quadratic", "smoothing"],
    ModelParams: ["trolley_mass", "payload_mass", "rope_length", "gravity", "pivot_damping",
                  "smoothing"],
    RailParams: ["distance", "limit", "hard_stop", "target_position"],
    InitialParams: ["swing_deg", "swing_rate_deg_s", "position", "velocity"],
    SimulationSettings: ["t_final", "control_period", "rtol", "atol", "max_swing_deg"],
}
ALL_MODELS = [*FLOAT_FIELDS, Disturbance]
FLOAT_CASES = [(cls, f) for cls, fields in FLOAT_FIELDS.items() for f in fields]
FLOAT_CASES += [(Disturbance, "time"), (Disturbance, "swing_deg")]


def make(cls, **kw):
    """Construct with valid defaults (Disturbance has required fields)."""
    if cls is Disturbance:
        kw = {"time": 1.0, "swing_deg": 2.0, **kw}
    return cls(**kw)


def test_float_field_list_is_complete():
    for cls in ALL_MODELS:
        floats = {n for n, f in cls.model_fields.items()
                  if f.annotation in (float, float | None)}
        listed = {f for c, f in FLOAT_CASES if c is cls}
        assert floats == listed, cls.__name__


@pytest.mark.parametrize("value", NONFINITE, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("cls,name", FLOAT_CASES,
                         ids=[f"{c.__name__}.{f}" for c, f in FLOAT_CASES])
def test_nonfinite_rejected_everywhere(cls, name, value):
    # NaN in particular: a guard 'v <= 0' is False for NaN and would let it through
    with pytest.raises(ValidationError) as ei:
        make(cls, **{name: value})
    assert ei.value.errors()[0]["loc"] == (name,)


@pytest.mark.parametrize("cls,name", [
    (PlantParams, "trolley_mass"), (PlantParams, "payload_mass"),
    (PlantParams, "rope_length"), (PlantParams, "gravity"),
    (ModelParams, "trolley_mass"), (ModelParams, "payload_mass"),
    (ModelParams, "rope_length"), (ModelParams, "gravity"), (ModelParams, "smoothing"),
    (FrictionParams, "smoothing"), (RailParams, "limit"),
    (SimulationSettings, "t_final"), (SimulationSettings, "control_period"),
    (SimulationSettings, "rtol"), (SimulationSettings, "atol"),
    (SimulationSettings, "max_swing_deg"), (Disturbance, "time"),
])
def test_strictly_positive_fields(cls, name):
    for bad in (0.0, -0.0, -1e-300, -1.0):
        with pytest.raises(ValidationError):
            make(cls, **{name: bad})
    # the smallest positive normal float is valid (only the sign is constrained) except
    # where a model-level rule adds more (rail limit vs distance)
    if cls is RailParams:
        assert RailParams(distance=1e-3, limit=1e-3).limit == 1e-3
    elif cls is SimulationSettings and name in ("t_final", "control_period"):
        # control_period <= t_final and a bounded step count: both tiny is one period
        s = SimulationSettings(t_final=1e-300, control_period=1e-300)
        assert (getattr(s, name), s.n_periods) == (1e-300, 1)
    else:
        assert getattr(make(cls, **{name: 1e-300}), name) == 1e-300


@pytest.mark.parametrize("cls", [PlantParams, ModelParams])
def test_pivot_damping_non_negative(cls):
    assert cls(pivot_damping=0.0).pivot_damping == 0.0
    assert cls(pivot_damping=3.0).pivot_damping == 3.0
    for bad in (-1e-300, -0.1):
        with pytest.raises(ValidationError):
            cls(pivot_damping=bad)


def test_friction_signs():
    assert FrictionParams(static=0.0).static == 0.0
    assert FrictionParams(quadratic=0.0).quadratic == 0.0
    assert FrictionParams(quadratic=-2.0).quadratic == -2.0
    with pytest.raises(ValidationError):
        FrictionParams(static=-1e-300)
    # k_r > 0 would make -k_r |v| v push the trolley along: rejected
    with pytest.raises(ValidationError):
        FrictionParams(quadratic=1e-300)


def test_defaults_are_the_documented_ones():
    pl, fr = PlantParams(), FrictionParams()
    assert (pl.trolley_mass, pl.payload_mass, pl.rope_length, pl.gravity,
            pl.pivot_damping) == (7.0, 1.0, 0.8, 9.8, 0.0)
    assert (fr.static, fr.quadratic, fr.smoothing) == (4.4, -0.5, 0.01)
    rail = RailParams()
    assert (rail.distance, rail.limit, rail.hard_stop) == (0.6, 0.302, None)


@pytest.mark.parametrize("cls", ALL_MODELS)
def test_unknown_keys_rejected(cls):
    with pytest.raises(ValidationError) as ei:
        make(cls, not_a_field=1.0)
    assert ei.value.errors()[0]["type"] == "extra_forbidden"


@pytest.mark.parametrize("cls", ALL_MODELS)
def test_models_are_frozen(cls):
    obj = make(cls)
    name = next(iter(cls.model_fields))
    before = getattr(obj, name)
    with pytest.raises(ValidationError) as ei:
        setattr(obj, name, before)
    assert ei.value.errors()[0]["type"] == "frozen_instance"
    assert getattr(obj, name) == before


def test_initial_swing_open_interval():
    for bad in (90.0, -90.0, 120.0):
        with pytest.raises(ValidationError):
            InitialParams(swing_deg=bad)
    assert InitialParams(swing_deg=89.9).swing_deg == 89.9
    assert InitialParams(swing_rate_deg_s=-500.0).swing_rate_deg_s == -500.0


def test_simulation_settings_bounds():
    for kw in ({"control_period": 1.0 + 1e-12}, {"t_final": 1e5 * (1 + 1e-12)},
               {"rtol": 1.0}, {"atol": 1.0}, {"substeps": 0}, {"substeps": 1001},
               {"substeps": 1.5}, {"seed": -1}, {"max_swing_deg": 180.0 + 1e-9},
               {"mode": "euler"}, {"method": "rk4"}):
        with pytest.raises(ValidationError):
            SimulationSettings(**kw)
    s = SimulationSettings(control_period=1.0, substeps=1000, max_swing_deg=180.0,
                           mode="continuous", method="Radau")
    assert (s.control_period, s.substeps, s.max_swing_deg) == (1.0, 1000, 180.0)


def test_n_periods_rounds_instead_of_truncating():
    # 15 / 1e-3 = 14999.999999999998 in floating point: truncation would lose a period
    assert SimulationSettings(t_final=15.0, control_period=1e-3).n_periods == 15000
    assert SimulationSettings(t_final=0.3, control_period=0.1).n_periods == 3
    # never zero periods: a horizon shorter than one period is refused, one period is one
    assert SimulationSettings(t_final=1e-3, control_period=1e-3).n_periods == 1
    with pytest.raises(ValidationError, match="control_period = 0.001 s: must be <= "
                                              "simulation.t_final = 0.0001 s"):
        SimulationSettings(t_final=1e-4, control_period=1e-3)


# ----------------------------------------------------------------------------------------
# Rail
# ----------------------------------------------------------------------------------------

def test_rail_feasibility_distance_below_twice_limit():
    with pytest.raises(ValidationError, match="infeasible"):
        RailParams(distance=0.6, limit=0.3)  # p_d = 2 chi: target on the limit
    with pytest.raises(ValidationError, match="infeasible"):
        RailParams(distance=0.7, limit=0.3)
    assert RailParams(distance=0.6, limit=0.30000001).limit == 0.30000001


def test_rail_hard_stop_beyond_limit():
    with pytest.raises(ValidationError, match="hard_stop"):
        RailParams(limit=0.4, hard_stop=0.4)
    with pytest.raises(ValidationError, match="hard_stop"):
        RailParams(limit=0.4, hard_stop=0.2)
    assert RailParams(limit=0.4, hard_stop=0.41).hard_stop == 0.41


def test_rail_derived_properties():
    r = RailParams(distance=0.5, limit=0.375)  # binary-exact values: exact arithmetic
    assert r.start == -0.25
    assert r.target == 0.25
    assert r.clearance == 0.125
    assert r.stop == 0.875  # default: limit + 0.5
    r2 = RailParams(distance=0.5, limit=0.375, hard_stop=2.0)
    assert r2.stop == 2.0
    # the paper's rail: 0.302 - 0.3 in floating point is 2 mm to ~1e-17 m
    assert RailParams().clearance == pytest.approx(0.002, abs=1e-15)
    # properties, not fields (never serialized, never settable from input); the optional
    # key `target` (field target_position) overrides the default x_f = +p_d/2
    assert set(RailParams.model_fields) == {"distance", "limit", "hard_stop",
                                            "target_position"}


def test_initial_state_and_packing():
    rail = RailParams(distance=0.5, limit=0.375)
    s0 = initial_state(rail, InitialParams(swing_deg=30.0, swing_rate_deg_s=-90.0))
    np.testing.assert_array_equal(s0, [-0.25, 0.0, math.radians(30.0), math.radians(-90.0)])
    p = pack_plant(PlantParams(trolley_mass=2.0, payload_mass=3.0, rope_length=4.0,
                               gravity=5.0, pivot_damping=6.0),
                   FrictionParams(static=7.0, quadratic=-8.0, smoothing=0.5))
    assert p.shape == (N_PLANT,) and p.dtype == np.float64
    assert [p[i] for i in (P_M, P_m, P_l, P_g, P_d, P_FR0, P_KR, P_EPS)] == \
        [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, -8.0, 0.5]


def test_disturbance_rate_jump():
    pl = PlantParams(rope_length=2.45, gravity=9.8)  # sqrt(g/l) = 2 exactly
    assert pl.natural_frequency == 2.0
    assert Disturbance(time=1.0, swing_deg=-3.0).rate_jump(pl) == pytest.approx(
        math.radians(-3.0) * 2.0, rel=1e-15)


# ----------------------------------------------------------------------------------------
# build() -> InputError
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("value,shown", [(float("nan"), "nan"), (-1.0, "-1.0"),
                                         (0.0, "0.0"), (float("inf"), "inf")])
def test_build_names_the_dotted_field_and_value(value, shown):
    with pytest.raises(InputError) as ei:
        build(PlantParams, {"payload_mass": value}, "plant")
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith("plant.payload_mass = ")
    assert shown in msg
    assert isinstance(ei.value, ValueError)
    assert ei.value.__cause__ is None and ei.value.__suppress_context__


def test_build_unknown_key_and_nested_prefix():
    with pytest.raises(InputError) as ei:
        build(FrictionParams, {"statik": 1.0}, "friction")
    assert str(ei.value) == ("unknown key 'friction.statik' "
                             "(allowed: static, quadratic, smoothing)")
    with pytest.raises(InputError) as ei:
        build(SimulationSettings, {"substeps": 0}, "simulation")
    msg = str(ei.value)
    assert msg.startswith("simulation.substeps = 0") and "\n" not in msg


def test_build_model_level_rule_is_one_line():
    with pytest.raises(InputError) as ei:
        build(RailParams, {"distance": 0.7, "limit": 0.3}, "rail")
    msg = str(ei.value)
    assert "\n" not in msg
    assert "rail.distance" in msg and "0.7" in msg and "infeasible" in msg


def test_build_model_level_rule_is_not_prefixed_with_the_whole_input():
    # A model-level rule (no field location) already names its field; the message should
    # be that sentence, not 'rail = {<every input key>}: rail.distance = ...'.
    # format_validation_error means to do this ('and not loc'), but it tests loc after
    # the prefix has been joined in, so with a prefix the branch is never taken.
    with pytest.raises(InputError) as ei:
        build(RailParams, {"distance": 0.7, "limit": 0.3}, "rail")
    assert str(ei.value).startswith("rail.distance = 0.7 is infeasible"), str(ei.value)


def test_build_returns_the_model_when_valid():
    pl = build(PlantParams, {"payload_mass": 2.5}, "plant")
    assert isinstance(pl, PlantParams) and pl.payload_mass == 2.5
