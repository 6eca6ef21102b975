"""The hoisting crane's batch path (antiswing.hoist_run.run_hoist_packed, prange over the
single-run kernels of antiswing.hoist_loop): every row equals the run alone bit for bit,
ideal, digital and guarded runs, plants that need different RK4 substeps, runs that end early
(slack rope, rope range) beside runs that do not, and the campaign's rows through it."""

from __future__ import annotations

import numpy as np
import pytest

from antiswing.hoist_run import pack_hoist_sample, run_hoist_packed
from antiswing.scenario import load_scenario

DIGITAL = {"drive.force_limit": 40.0, "drive.lag": 0.004, "sensors.encoder_resolution": 1e-5,
           "sensors.angle_noise_deg": 0.05, "timing.jitter": 0.0004,
           "hoist.encoder_resolution": 1e-4, "hoist.drive_lag": 0.005}

GUARD = {"guard.enabled": True, "guard.rope_length": [0.38, 1.52],
         "guard.hoist_acceleration": 4.0, "guard.swing_bound_deg": 25.0,
         "guard.swing_rate_bound_deg_s": 120.0}

CASES = [
    ("transport-lower", {}),
    ("transport-lower", {"plant.payload_mass": 3.0, "hoist.equivalent_mass": 0.5}),
    ("transport-lift", {"hoist.speed": 0.5}),
    # a stiff hoist loop (k_dl / m_eff ~ 4300 1/s): more RK4 substeps per period
    ("transport-lower", {"hoist.velocity_gain": 8000.0, "hoist.equivalent_mass": 1.0}),
    # ends early: the rope goes slack when the lift is braked faster than g
    ("transport-lift", {"hoist.acceleration": 12.0, "hoist.speed": 0.5}),
    # ends early: the rope pays out past max_length
    ("transport-lower", {"model.payload_mass": 0.1, "hoist.target_length": 0.4,
                         "hoist.position_gain": 1.0, "hoist.velocity_gain": 0.0,
                         "hoist.max_length": 0.5}),
    ("transport-lower", {**DIGITAL, "simulation.seed": 1}),
    ("transport-lower", {**DIGITAL, "simulation.seed": 2, "plant.payload_mass": 2.0}),
    ("transport-lift", {**DIGITAL, "simulation.seed": 3}),
    # the rail guard on the moving rope: one more batch call (guarded digital runs)
    ("transport-lower", {**DIGITAL, **GUARD, "simulation.seed": 4}),
    ("transport-lift", {**DIGITAL, **GUARD, "simulation.seed": 5,
                        "plant.payload_mass": 2.5}),
]


# pd (stateless), smc (reads the measured rope) and shaper (reads it, a long packed
# vector); the adaptive law's internal state in the batch path is pinned on the fixed
# rope's batch (tests/test_open_engine.py) and through campaigns
@pytest.mark.parametrize("kind", ["pd", "smc", "shaper"])
def test_batch_rows_equal_single_runs_bit_for_bit(kind):
    base = {"simulation.t_final": 3.0}
    # the guarded batch is the same template for every law: pinned once, with pd (each
    # more compiled variant costs tens of seconds of numba on a cold cache)
    cases = CASES if kind == "pd" else [c for c in CASES if "guard.enabled" not in c[1]]
    scens = [load_scenario(name, {**base, **over}) for name, over in cases]
    runs = [pack_hoist_sample(s, s.make_controller(kind)) for s in scens]
    assert len({r.substeps for r in runs}) > 1  # the plants need different substeps
    # one ideal, one digital (and, for pd, one guarded) batch call
    assert len({r.group_key for r in runs}) == (3 if kind == "pd" else 2)
    acc, status = run_hoist_packed(runs)
    ended_early = 0
    for i, s in enumerate(scens):
        single = s.simulate(kind, record=False)
        assert np.array_equal(acc[i], single.info["accumulator"], equal_nan=True), cases[i]
        assert status[i, 1] == single.info["reason"]
        assert status[i, 2] == single.info["instants"]
        ended_early += single.status != "ok"
    assert ended_early >= 2  # slack rope and rope range, mixed in with completed runs


def test_campaign_on_the_hoist_uses_the_batch_path(tmp_path, monkeypatch):
    """A hoisting campaign sends its runs to run_hoist_packed (not to the one-by-one path of
    Python controllers), and its rows are the single runs' metrics."""
    import antiswing.campaign as campaign
    import antiswing.hoist_run as hoist_run
    from antiswing.campaign import build_spec, run_campaign

    calls = []
    original = hoist_run.run_hoist_packed

    def spy(runs):
        calls.append(len(runs))
        return original(runs)

    monkeypatch.setattr(hoist_run, "run_hoist_packed", spy)
    monkeypatch.setattr(campaign, "python_run", None)  # any Python path would fail
    spec = build_spec("transport-lower", n=4, vary=["plant.payload_mass=0.5:3"],
                      t_final=1.0, seed=2, controllers=("pd", "shaper"))
    rows = run_campaign(spec, tmp_path / "c", progress=False, figures=False).table.to_pylist()
    assert sum(calls) == 8 and len(rows) == 8
    for row in rows[:2]:
        single = load_scenario("transport-lower", {
            "simulation.t_final": 1.0, "plant.payload_mass": row["plant.payload_mass"],
            "simulation.seed": row["seed"]}).simulate(row["controller"], record=False)
        assert row["max_abs_theta_deg"] == single.metrics["max_abs_theta_deg"]
        assert row["final_error"] == single.metrics["final_error"]


def test_smc_reads_the_measured_rope_on_the_hoist():
    """The SMC law of [36] uses l: on the hoisting crane it reads the measured rope at
    every period (its gains unchanged), so each recorded force is the law evaluated at the
    row's state with l = the row's rope length, exactly; with the hoist locked it keeps
    the nominal model's l (the fixed-rope crane).  A hoist range reaching |alpha_21| is
    refused in one line (the law divides by l - alpha_21 cos theta)."""
    from antiswing.controllers.smc import S_l, smc_law
    from antiswing.errors import InputError

    scn = load_scenario("transport-lower", {"simulation.t_final": 3.0})
    r = scn.simulate("smc")
    ctrl = scn.make_controller("smc")
    cp = ctrl.packed.copy()
    z = np.zeros(1)
    rope = r.telemetry["rope_length"]
    assert rope[-1] - rope[0] > 0.4  # the rope moved
    for k in range(0, len(r.time), 97):
        cp[S_l] = rope[k]
        x, xd, th, thd = r.state[k]
        assert smc_law(r.time[k], x, xd, th, thd, cp, z, z) == r.force[k]
    assert ctrl.packed[S_l] == scn.model_params.rope_length == 0.4
    with pytest.raises(InputError, match=r"controller.smc.alpha_21 = 0.2: must satisfy "
                                         r"\|alpha_21\| < hoist.min_length = 0.2"):
        load_scenario("transport-lower", {"hoist.min_length": 0.2}).simulate("smc")
