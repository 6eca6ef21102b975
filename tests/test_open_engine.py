"""The open engine (issue 12, part 1-2): a user's compiled law runs in the same generated
loop as the built-ins, bit for bit; references to controllers work from the command line,
TOML and entry points; bad references are one line.

The examples in ``examples/`` are the laws under test, so the tests run them.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import antiswing as asw
from antiswing.cli import main
from antiswing.engine import pack_run, run_packed
from antiswing.errors import InputError
from antiswing.laws import resolve_controller

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "compiled_pd.py"
PY_EXAMPLE = ROOT / "examples" / "python_pd.py"
SHORT = {"simulation.t_final": 3.0}


@pytest.fixture(scope="module")
def my_pd():
    return resolve_controller(f"{EXAMPLE}:MyPD")


def _rows(camp, controller):
    """The campaign rows of one controller, without the controller column."""
    df = camp.to_pandas()
    return df[df.controller == controller].drop(columns=["controller"]).reset_index(drop=True)


def _same(a, b):
    assert a.status == b.status
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.force, b.force)
    assert a.metrics == b.metrics


@pytest.mark.parametrize("overrides", [
    {},
    # the digital loop with every effect and the guard
    {"drive.force_limit": 40.0, "drive.delay": 0.003, "drive.lag": 0.004,
     "sensors.encoder_resolution": 1e-5, "sensors.velocity_filter": 0.005,
     "sensors.angle_noise_deg": 0.01, "timing.jitter": 0.0004, "guard.enabled": True},
    {"simulation.mode": "continuous"},
], ids=["ideal", "digital+guard", "continuous"])
def test_compiled_user_pd_equals_builtin_bit_for_bit(my_pd, overrides):
    scen = asw.load_scenario("exp1", {**SHORT, **overrides})
    user = scen.simulate(controller=scen.make_controller(f"{EXAMPLE}:MyPD"))
    builtin = scen.simulate("pd")
    _same(user, builtin)
    assert user.controller == "my-pd"
    # its telemetry is the position error at the recorded (true) states
    np.testing.assert_array_equal(user.telemetry["position_error"],
                                  user.state[:, 0] - scen.rail.target)


def test_user_law_in_the_batch_path_equals_its_single_run(my_pd):
    """run_packed (the campaign's compiled batch kernel, prange over samples) gives each
    sample exactly the single run's accumulator, for the user law as for the built-in."""
    scen = asw.load_scenario("exp1", SHORT)
    runs, singles = [], []
    for m in (0.5, 1.0, 2.5):
        s = scen.with_overrides({"plant.payload_mass": m})
        runs += [s.packed(f"{EXAMPLE}:MyPD"), s.packed("pd")]
        singles.append(s.simulate(controller=s.make_controller(f"{EXAMPLE}:MyPD"),
                                  record=False))
    acc, status = run_packed(runs)
    for i, single in enumerate(singles):
        np.testing.assert_array_equal(acc[2 * i], single.info["accumulator"])
        np.testing.assert_array_equal(acc[2 * i], acc[2 * i + 1])  # = the built-in pd
        assert status[2 * i, 0] == 0


def test_campaign_rows_of_a_user_law_equal_the_builtin(tmp_path):
    camp = asw.run_campaign("exp1", n=6, out=tmp_path / "c",
                            controllers=f"pd,{EXAMPLE}:MyPD",
                            vary={"plant.payload_mass": (0.5, 3.0)}, t_final=2.0,
                            figures=False)
    a, b = _rows(camp, "pd"), _rows(camp, "my-pd")
    assert len(a) == 6
    assert a.equals(b)


def test_internal_state_is_forward_euler_in_sampled_mode():
    """z_{k+1} = z_k + T (x_k - x_f): the integrator of the PID example, after N periods,
    is the left Riemann sum of the error at the samples (the loop's rule for every law)."""
    scen = asw.load_scenario("exp1", {"simulation.t_final": 2.0,
                                      "simulation.control_period": 0.01})
    ctrl = scen.make_controller(f"{EXAMPLE}:PIDWithSwingDamping")
    r = scen.simulate(controller=ctrl)
    T = scen.simulation.control_period
    z = 0.0
    for x in r.state[:-1, 0]:  # the last sample does not advance z
        z += T * (x - scen.rail.target)
    assert r.info["internal_final"][0] == pytest.approx(z, rel=1e-12, abs=1e-15)


def test_internal_state_is_an_ode_state_in_continuous_mode():
    """In continuous mode the integrator is integrated by the solver with the plant: its
    final value equals the integral of the error along the recorded trajectory (trapezoid
    on a 1 ms grid: error O(h^2 max|x''|) ~ 1e-7 m s)."""
    scen = asw.load_scenario("exp1", {"simulation.t_final": 2.0,
                                      "simulation.mode": "continuous"})
    r = scen.simulate(controller=scen.make_controller(f"{EXAMPLE}:PIDWithSwingDamping"))
    e = r.state[:, 0] - scen.rail.target
    integral = float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(r.time)))
    assert r.info["internal_final"][0] == pytest.approx(integral, abs=1e-6)


def test_gains_are_validated_like_the_builtins(my_pd):
    assert my_pd(k_p=12.0).gains.k_p == 12.0
    with pytest.raises(InputError, match=r"controller\.my-pd\.k_p.*greater than 0"):
        my_pd(k_p=-1.0)
    with pytest.raises(InputError, match=r"controller\.my-pd\.k_x"):
        my_pd(k_x=1.0)
    scen = asw.load_scenario("exp1", {**SHORT, "controller.my-pd.k_p": 12.0})
    via_toml = scen.simulate(controller=scen.make_controller(f"{EXAMPLE}:MyPD"))
    via_kw = asw.load_scenario("exp1", SHORT).simulate(controller=my_pd(k_p=12.0))
    _same(via_toml, via_kw)
    with pytest.raises(InputError, match=r"controller\.my-pd\.k_d"):
        asw.load_scenario("exp1", {"controller.my-pd.k_d": -3.0}).make_controller(
            f"{EXAMPLE}:MyPD")


def test_toml_kind_is_a_reference_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "laws.py").write_text(EXAMPLE.read_text())
    scen_file = tmp_path / "crane.toml"
    scen_file.write_text(textwrap.dedent("""
        [simulation]
        t_final = 3.0
        [controller]
        kind = "laws.py:MyPD"
        [controller.my-pd]
        k_p = 12.0
        """))
    r = asw.simulate_scenario(scen_file)
    assert r.controller == "my-pd"
    # the same law and gains as the built-in pd with k_p = 12, on the same scenario
    b = asw.load_scenario(scen_file, {"controller.kind": "pd",
                                      "controller.pd.k_p": 12.0}).simulate()
    _same(r, b)


def test_a_python_controller_runs_from_a_file_reference():
    scen = asw.load_scenario("exp1", SHORT)
    r = scen.simulate(controller=scen.make_controller(f"{PY_EXAMPLE}:PythonPD"))
    # same law, same operation order as the compiled pd: the Python loop gives its bits
    _same(r, scen.simulate("pd"))


BAD = """
import antiswing as asw


class Broken(asw.CompiledController):
    name = "broken"
    gains = {"k": 1.0}

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        return {"not": "a force"}[x]


class NoneForce(asw.CompiledController):
    name = "none-force"

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        zdot[0] = 0.0


class NotAController:
    pass
"""


@pytest.mark.parametrize("ref, message", [
    ("missing.py:X", r"controller 'missing\.py:X': no such file"),
    ("{ex}:Nope", r"has no 'Nope'"),
    ("{bad}:NotAController", r"is not a controller"),
    ("{bad}:Broken", r"controller 'broken' \(Broken\.kernel\) does not compile"),
    ("{bad}:NoneForce", r"controller 'none-force' \(NoneForce\.kernel\) returns None"),
    ("no_such_module_xyz:Law", r"cannot import 'no_such_module_xyz'"),
    ("nosuchlaw", r"not a known controller \(one of pd, adaptive, active, smc, lqr_scheduled, "
                  r"shaper, mpc, nmpc, planner, open-loop, operator"),
    ("{ex}:MyPD --set controller.my-pd.k_p=-1", r"controller\.my-pd\.k_p"),
    ("pd --set controller.adaptve.k_p=1", r"unknown key 'controller\.adaptve' \(did you mean "
                                          r"'adaptive'\?\)"),
])
def test_bad_controller_references_are_one_line_exit_2(tmp_path, capsys, ref, message):
    bad = tmp_path / "bad_laws.py"
    bad.write_text(BAD)
    args = ref.format(ex=EXAMPLE, bad=bad).split()
    before = sorted(os.listdir(tmp_path))
    code = main(["simulate", "exp1", "--out", str(tmp_path / "out"), "--controller", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert __import__("re").search(message, err), err
    assert sorted(os.listdir(tmp_path)) == before  # nothing written


def test_class_definition_errors_name_the_class():
    with pytest.raises(InputError, match=r"Wrong\.kernel: must take 9 positional"):
        class Wrong(asw.CompiledController):
            name = "wrong"

            @staticmethod
            def kernel(t, x):
                return 0.0
    with pytest.raises(InputError, match=r"Taken\.name = 'pd': taken by a built-in"):
        class Taken(asw.CompiledController):
            name = "pd"

            @staticmethod
            def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
                return 0.0
    with pytest.raises(InputError, match=r"Gains\.gains\['k'\] = 'x'"):
        class Gains(asw.CompiledController):
            name = "gains"
            gains = {"k": "x"}

            @staticmethod
            def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
                return 0.0


def _python(code: str, env_extra: dict, cwd: Path) -> str:
    env = dict(os.environ, **env_extra)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env_extra.get("PYTHONPATH", "")])
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=cwd, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout.strip()


LAW_V = """
import antiswing as asw


class Gain(asw.CompiledController):
    name = "gain-law"
    gains = {{"k": 10.0}}

    @staticmethod
    def kernel(t, x, xdot, theta, thetadot, gains, ctx, z, zdot):
        return {expr}
"""


def test_an_edited_law_is_recompiled_never_a_stale_cached_loop(tmp_path):
    """The loop generated for a law is cached on disk; after an edit of the law's file a
    new process must run the new law (the cache key includes the file), and an unchanged
    file must load the cached loop (a cache hit, no compile)."""
    cache = tmp_path / "cache"
    law = tmp_path / "law.py"
    code = ("import antiswing as asw\n"
            "s = asw.load_scenario('exp1', {'simulation.t_final': 1.0})\n"
            "c = s.make_controller('law.py:Gain')\n"
            "r = s.simulate(controller=c, record=False)\n"
            "print(repr(r.metrics['max_abs_force']), "
            "sum(c.loops().run_crane.stats.cache_hits.values()))\n")
    env = {"NUMBA_CACHE_DIR": str(cache)}
    law.write_text(LAW_V.format(expr="-gains[0] * (x - ctx[asw.CTX_TARGET])"))
    f1, hits1 = _python(code, env, tmp_path).split()
    f1b, hits1b = _python(code, env, tmp_path).split()
    law.write_text(LAW_V.format(expr="-2.0 * gains[0] * (x - ctx[asw.CTX_TARGET])"))
    f2, _ = _python(code, env, tmp_path).split()
    assert (hits1, hits1b) == ("0", "1")  # compiled once, then loaded
    assert f1 == f1b
    # the initial error is 0.6 m: the first force is k * 0.6 = 6 N, then 12 N
    assert float(f1) == pytest.approx(6.0, rel=1e-12)
    assert float(f2) == pytest.approx(12.0, rel=1e-12)


def test_entry_point_registration(tmp_path):
    """A package registering ``antiswing.controllers = ep-pd = mylaws:MyPD`` makes
    ``--controller ep-pd`` work (a distribution found on sys.path, as pip installs it)."""
    site = tmp_path / "site"
    (site / "mylaws").mkdir(parents=True)
    (site / "mylaws" / "__init__.py").write_text(EXAMPLE.read_text())
    dist = site / "mylaws-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mylaws\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[antiswing.controllers]\nep-pd = mylaws:MyPD\n")
    code = ("import json, antiswing as asw\n"
            "from antiswing.cli import main\n"
            "from antiswing.laws import known_names\n"
            "print('ep-pd' in known_names())\n"
            "main(['simulate', 'exp1', '--controller', 'ep-pd', '--t-final', '1', '--json'])\n")
    out = _python(code, {"PYTHONPATH": str(site)}, tmp_path)
    assert out.splitlines()[0] == "True"
    assert '"controller": "my-pd"' in out


def test_ctx_holds_the_rail_and_the_nominal_model(my_pd):
    scen = asw.load_scenario("exp1", {"model.rope_length": 0.9, "rail.target": 0.25})
    c = scen.make_controller(f"{EXAMPLE}:MyPD")
    ctx = c.context()
    assert ctx[asw.CTX_TARGET] == 0.25
    assert ctx[asw.CTX_LIMIT] == scen.rail.limit
    assert ctx[asw.CTX_ROPE_LENGTH] == 0.9
    assert ctx[asw.CTX_GRAVITY] == scen.model_params.gravity
    assert math.isclose(ctx[asw.CTX_TROLLEY_MASS], scen.model_params.trolley_mass)
    # the packed array the loop passes: gains in declared order, then ctx
    np.testing.assert_array_equal(c.packed, np.r_[c.gains.k_p, c.gains.k_d, ctx])
    pr = pack_run(c, scen.plant, scen.friction, scen.rail, scen.initial, scen.simulation)
    assert pr.law is type(c)


# ------------------------------------------------------------------ open loop (kind open-loop)

def test_open_loop_law_is_piecewise_constant():
    c = asw.OpenLoopController([0.5, 1.0, 2.0], [3.0, -4.0, 5.0])
    z = np.zeros(0)
    assert [c.law(t, np.zeros(4), z)[0] for t in (0.0, 0.4999, 0.5, 0.99, 1.0, 1.5, 2.0, 99.0)] \
        == [0.0, 0.0, 3.0, 3.0, -4.0, -4.0, 5.0, 5.0]


def test_open_loop_replay_of_a_closed_loop_run_reproduces_it_bit_for_bit():
    """The forces the pd law applied at each sample, given back as an open-loop table
    (breakpoints k T), drive the same plant through the same trajectory, bit for bit:
    the same kernel and the same loop, only the law differs."""
    scen = asw.load_scenario("exp1", {"simulation.t_final": 2.0})
    closed = scen.simulate("pd")
    T = scen.simulation.control_period
    times = [k * T for k in range(len(closed.time))]
    replay = scen.simulate(controller=asw.OpenLoopController(times, closed.force))
    _same(replay, closed)


def test_open_loop_from_toml_runs_in_simulate_and_campaign(tmp_path):
    f = tmp_path / "push.toml"
    f.write_text(textwrap.dedent("""
        [simulation]
        t_final = 1.0
        [controller]
        kind = "open-loop"
        [[open_loop]]
        time = 0.0
        force = 5.0
        [[open_loop]]
        time = 0.5
        force = -5.0
        """))
    r = asw.simulate_scenario(f)
    assert r.controller == "open-loop"
    assert r.force[0] == 5.0 and r.force[-1] == -5.0
    assert r.metrics["max_abs_force"] == 5.0
    camp = asw.run_campaign(f, n=3, out=tmp_path / "c", controllers="open-loop,pd",
                            vary={"plant.payload_mass": (0.5, 3.0)}, figures=False)
    df = camp.to_pandas()
    row = df[(df.controller == "open-loop") & (df["sample"] == 0)].iloc[0]
    single = asw.load_scenario(f, {"plant.payload_mass": float(row["plant.payload_mass"]),
                                   "simulation.seed": int(row["seed"])}).simulate(record=False)
    assert row["final_error"] == single.metrics["final_error"]


@pytest.mark.parametrize("overrides, message", [
    ({"controller.kind": "open-loop"}, r"needs \[\[open_loop\]\] breakpoints"),
])
def test_open_loop_bad_input(overrides, message):
    with pytest.raises(InputError, match=message):
        asw.load_scenario("exp1", overrides)


def test_open_loop_bad_tables(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[[open_loop]]\ntime = 1.0\nforce = 1.0\n[[open_loop]]\ntime = 1.0\n"
                 "force = 2.0\n")
    with pytest.raises(InputError, match=r"open_loop\.time = \[1\.0, 1\.0\]: .*strictly "
                                         r"increasing"):
        asw.load_scenario(f)
    with pytest.raises(InputError, match=r"must be >= 0 and strictly increasing"):
        asw.OpenLoopController([0.0, -1.0], [1.0, 2.0])
    with pytest.raises(InputError, match=r"same length"):
        asw.OpenLoopController([0.0, 1.0], [1.0])


def test_python_controller_in_a_campaign_equals_the_compiled_law(tmp_path):
    """A Python controller runs in a campaign through worker processes; with the same law
    as the built-in pd, its rows equal the compiled pd's, bit for bit."""
    camp = asw.run_campaign("exp1", n=3, out=tmp_path / "c",
                            controllers=f"pd,{PY_EXAMPLE}:PythonPD",
                            vary={"plant.payload_mass": (0.5, 3.0)}, t_final=1.0,
                            figures=False)
    a, b = _rows(camp, "pd"), _rows(camp, "python-pd")
    assert len(b) == 3
    assert a.equals(b)


def test_study_runs_a_user_law_beside_the_builtin(tmp_path):
    """``study digital --controllers pd,FILE.py:MyPD``: every level pairs the user law with
    the built-in it copies, and their summaries are identical (same rows, bit for bit)."""
    from antiswing.study import run_study

    res = run_study("exp1", tmp_path / "s", n=2, t_final=0.5, factors=["friction"],
                    progress=False, controllers=f"pd,{EXAMPLE}:MyPD")
    assert res["controllers"] == ["pd", "my-pd"]
    for level in res["factors"]["friction"]["levels"]:
        assert level["controllers"]["my-pd"] == level["controllers"]["pd"]
