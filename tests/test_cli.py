"""The command line: exit codes, one-line errors, JSON output, files written."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from antiswing.cli import main
from antiswing.metrics import METRIC_KEYS


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_version_runs_as_a_console_script():
    proc = subprocess.run([sys.executable, "-m", "antiswing", "--version"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert proc.stdout.strip() == "antiswing 0.1.0"


def test_simulate_json_has_every_documented_key_and_no_infinity(capsys):
    code, out, _ = run(["simulate", "exp1", "--json", "--t-final", "3"], capsys)
    assert code == 0
    assert "Infinity" not in out and "NaN" not in out
    data = json.loads(out)
    for key in (*METRIC_KEYS, "status", "scenario", "controller", "mode"):
        assert key in data
    assert data["status"] == "ok" and data["controller"] == "adaptive"
    # 3 s with the default friction: the trolley has not arrived; no settling time exists
    assert data["settling_time"] is None and data["arrival_time"] is None
    # the trolley starts at -p_d/2 = -0.3 m, 2 mm from -chi
    assert data["min_x"] == -0.3
    assert math.isclose(data["lower_margin"], 0.002, rel_tol=1e-9)


def test_json_metrics_equal_the_library_bit_for_bit(capsys):
    import antiswing as asw

    code, out, _ = run(["simulate", "exp1", "--json", "--controller", "smc", "--t-final", "2",
                        "--set", "friction.static=0.5"], capsys)
    assert code == 0
    data = json.loads(out)
    lib = asw.load_scenario("exp1", {"simulation.t_final": 2.0, "friction.static": 0.5}
                            ).simulate("smc").metrics
    for k, v in lib.items():
        assert data[k] == v, k


def test_out_writes_png_csv_and_json(tmp_path, capsys):
    code, _, _ = run(["simulate", "exp2-case3", "--t-final", "6", "--out", str(tmp_path)],
                     capsys)
    assert code == 0
    stem = tmp_path / "exp2-case3_adaptive_sampled"
    png = stem.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    csv = stem.with_suffix(".csv").read_text().splitlines()
    header = csv[0].split(",")
    assert header[:6] == ["time", "x", "xdot", "theta", "thetadot", "force"]
    assert "omega_hat_f_r0" in header and "lyapunov" in header
    rows = np.array([[float(v) for v in ln.split(",")] for ln in csv[1:]])
    assert rows.shape == (6001, len(header))
    # the kick at 5 s adds 2.5 deg * sqrt(g/l) to thetadot between two samples
    k = 5000
    jump = rows[k, 4] - rows[k - 1, 4]
    assert math.isclose(jump, math.radians(2.5) * math.sqrt(9.8 / 0.8), rel_tol=0.05)
    summary = json.loads(stem.with_suffix(".json").read_text())
    assert summary["status"] == "ok"


def test_scenarios_lists_the_bundled_ones(capsys):
    code, out, _ = run(["scenarios"], capsys)
    assert code == 0
    names = [ln.split()[0] for ln in out.strip().splitlines()]
    assert names == ["exp1", "exp2-case1", "exp2-case2", "exp2-case3", "operator-stop",
                     "transport-lift", "transport-lower"]
    # the descriptions start in one column
    assert len({ln.index(ln.split()[1]) for ln in out.strip().splitlines()}) == 1


def test_design_lqr_reproduces_the_published_gains_with_M_5(capsys):
    code, out, _ = run(["design", "lqr", "exp1", "--set", "model.trolley_mass=5", "--json"],
                       capsys)
    assert code == 0
    g = json.loads(out)["gains"]
    assert [round(g[k], 4) for k in ("k1", "k2", "k3", "k4")] == [8.1650, 16.2601, -19.8502,
                                                                   -4.2079]
    eig = json.loads(out)["eigenvalues"]
    assert all(e["re"] < 0 for e in eig)


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "exp1", "--set", "plant.paylod_mass=1"], "unknown key 'plant.paylod_mass'"),
    (["simulate", "exp1", "--set", "plant.payload_mass=-1"], "plant.payload_mass = -1"),
    (["simulate", "exp1", "--set", "plant.payload_mass=nan"], "plant.payload_mass"),
    (["simulate", "exp1", "--set", "rail.distance=0.7"], "rail.distance = 0.7"),
    (["simulate", "exp1", "--set", "controller.adaptive.gamma=[1,2]"], "exactly 6 entries"),
    (["simulate", "exp1", "--set", "nonsense"], "expected section.key=value"),
    (["simulate", "exp1", "--bogus"], "unrecognized arguments: --bogus"),
    (["simulate", "exp1", "--controller", "lqr"], "controller 'lqr': not a known controller (one "
     "of pd, adaptive, active, smc, lqr_scheduled, shaper, mpc, nmpc, planner, open-loop, "
     "operator"),
    (["simulate", "exp1", "--t-final", "-1"], "--t-final = '-1'"),
    (["simulate", "exp1", "--seed", "x"], "--seed = 'x'"),
    (["simulate", "no-such-scenario"], "neither a bundled scenario"),
    (["simulate", "exp1", "--mode", "continuous", "--controller", "smc",
      "--set", "controller.smc.switching=sign"], "discontinuous"),
    (["design", "lqr", "exp1", "--q", "1,2,3"], "must have 4 entries"),
    (["simulate", "exp1", "--set", "timing.jitter=0.5"], "timing.jitter = 0.5"),
])
def test_bad_input_is_one_line_exit_2(argv, needle, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err and out == ""


def test_malformed_toml_and_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\ntrolley_mass = 7\n")
    code, _, err = run(["simulate", str(bad)], capsys)
    assert code == 2 and "malformed TOML" in err and len(err.strip().splitlines()) == 1
    typo = tmp_path / "typo.toml"
    typo.write_text("[plant]\ntrolley_mas = 7\n")
    code, _, err = run(["simulate", str(typo)], capsys)
    assert code == 2 and "unknown key 'plant.trolley_mas'" in err


def test_a_user_scenario_file_runs_and_defaults_model_to_plant(tmp_path, capsys):
    f = tmp_path / "mine.toml"
    f.write_text('[plant]\npayload_mass = 2.0\n[controller]\nkind = "smc"\n'
                 "[simulation]\nt_final = 1.0\n")
    code, out, _ = run(["simulate", str(f), "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    assert data["scenario"] == "mine" and data["controller"] == "smc"
    from antiswing.scenario import load_scenario

    assert load_scenario(str(f)).model_params.payload_mass == 2.0


def test_diverged_run_exits_3_with_a_status(capsys):
    # the printed signs of (45) are unstable: the swing grows until the swing limit
    code, out, _ = run(["simulate", "exp1", "--controller", "active", "--json",
                        "--set", "controller.active.form=printed", "--set", "friction.static=0",
                        "--set", "simulation.max_swing_deg=30"], capsys)
    assert code == 3
    data = json.loads(out)
    assert data["status"] == "diverged" and "max_swing_deg" in data["message"]


def _all_subparsers(parser, prefix=()):
    """(command path, parser) of every leaf subcommand."""
    import argparse

    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, sp in subs[0].choices.items():
        yield from _all_subparsers(sp, (*prefix, name))


def test_every_option_says_what_it_is_and_its_default():
    from antiswing.cli import build_parser

    seen = 0
    for path, sp in _all_subparsers(build_parser()):
        for action in sp._actions:
            if not action.option_strings or action.dest in ("help",):
                continue
            seen += 1
            text = sp._get_formatter()._expand_help(action) if action.help else ""
            where = f"{' '.join(path)} {action.option_strings[0]}"
            assert len(text) > 20, where  # what it is
            assert "default" in text or "required" in text, where
            if action.default not in (None, False, [], "==SUPPRESS=="):
                assert str(action.default if not isinstance(action.default, float)
                           else f"{action.default:g}") in text, (where, text)
    assert seen >= 40  # every subcommand's options were looked at


def test_help_names_units_of_physical_options():
    from antiswing.cli import build_parser

    for path, sp in _all_subparsers(build_parser()):
        for action in sp._actions:
            if action.dest in ("t_final", "fps"):
                assert "[s]" in action.help or "[1/s]" in action.help, (path, action.dest)


def test_scenarios_show_prints_the_bundled_toml(capsys, tmp_path):
    from importlib import resources

    code, out, _ = run(["scenarios", "show", "exp1"], capsys)
    assert code == 0
    assert out == (resources.files("antiswing.scenarios") / "exp1.toml").read_text()
    # what it prints is a scenario file that runs as given
    path = tmp_path / "mine.toml"
    path.write_text(out)
    code, out2, _ = run(["simulate", str(path), "--json", "--t-final", "0.5"], capsys)
    code1, out1, _ = run(["simulate", "exp1", "--json", "--t-final", "0.5"], capsys)
    assert code == code1 == 0
    a, b = json.loads(out2), json.loads(out1)
    a.pop("scenario"), b.pop("scenario")
    assert a == b
    code, out, err = run(["scenarios", "show", "nope"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "'nope'" in err and "exp1" in err  # names the value and the allowed ones


def test_simulate_summary_says_when_the_run_did_not_arrive(capsys):
    from antiswing.scenario import load_scenario

    code, out, _ = run(["simulate", "exp1"], capsys)
    assert code == 0
    m = load_scenario("exp1").simulate("adaptive", record=False).metrics
    assert m["arrival_time"] is None and m["final_error"] < -0.1
    short = round(-m["final_error"] * 1e3)
    assert f"did not arrive: ends {short} mm short of x_f = 0.3 m" in out
    # without friction the adaptive law arrives, and the line says so
    code, out, _ = run(["simulate", "exp1", "--set", "friction.static=0"], capsys)
    m0 = load_scenario("exp1", {"friction.static": 0.0}).simulate("adaptive").metrics
    assert code == 0 and m0["arrival_time"] is not None
    assert f"arrived at x_f = 0.3 m at t = {m0['arrival_time']:.3g} s" in out


def test_arrival_line_direction_and_leaving_again():
    from antiswing.cli import arrival_line

    # moving towards -x: ending above the target is short of it
    assert "short of" in arrival_line({"final_error": 0.01, "arrival_time": None}, 0.3, -0.3)
    assert "past" in arrival_line({"final_error": -0.01, "arrival_time": None}, 0.3, -0.3)
    line = arrival_line({"final_error": 0.02, "arrival_time": 3.0}, -0.3, 0.3)
    assert line.startswith("arrived at t = 3 s but did not stay: ends 20 mm past")


def test_readme_synopsis_lists_every_option():
    from pathlib import Path

    from antiswing.cli import build_parser

    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text()
    block = text[text.index("## Command line"):]
    block = block[block.index("```") + 3:]
    block = block[:block.index("```")]
    lines = block.splitlines()
    for path, sp in _all_subparsers(build_parser()):
        options = [o for a in sp._actions for o in a.option_strings
                   if o.startswith("--") and o != "--help"]
        if not options:  # (scenarios list / show)
            continue
        # the synopsis of this subcommand: its first line and the continuation lines
        start = next(i for i, ln in enumerate(lines)
                     if ln.startswith("antiswing " + " ".join(path)))
        end = next((i for i in range(start + 1, len(lines))
                    if lines[i].startswith("antiswing ")), len(lines))
        synopsis = " ".join(lines[start:end])
        for opt in options:
            assert opt in synopsis, (path, opt)


def test_safety_cbf_is_the_controller_behind_the_cbf_filter(capsys):
    """--safety cbf runs the scenario's (or --controller's) law behind the CBF rail filter:
    the same run as --controller cbf:NAME, bit for bit."""
    base = ["simulate", "exp1", "--t-final", "3", "--json"]
    code, out_a, _ = run([*base, "--safety", "cbf"], capsys)
    assert code == 0
    code, out_b, _ = run([*base, "--controller", "cbf:adaptive"], capsys)
    assert code == 0
    a, b = json.loads(out_a), json.loads(out_b)
    assert a["controller"] == "adaptive+cbf" and a == b
    code, out_c, _ = run([*base, "--safety", "cbf", "--controller", "smc"], capsys)
    assert code == 0 and json.loads(out_c)["controller"] == "smc+cbf"


def test_safety_guard_is_the_guard(capsys):
    base = ["simulate", "exp1", "--t-final", "3", "--json", "--guard-force-limit", "50"]
    code, out_a, _ = run([*base, "--safety", "guard"], capsys)
    assert code == 0
    code, out_b, _ = run([*base, "--guard"], capsys)
    assert code == 0
    a, b = json.loads(out_a), json.loads(out_b)
    assert a == b and a["guard"]["label"] == "guard on, |F| <= 50 N"


@pytest.mark.parametrize("args, message", [
    (["--safety", "cbf", "--guard", "--guard-force-limit", "50"],
     "--safety cbf with --guard: choose one safety layer"),
    (["--safety", "bogus"], "argument --safety: invalid choice: 'bogus'"),
])
def test_bad_safety_is_one_line_exit_2(capsys, args, message):
    code, _, err = run(["simulate", "exp1", *args], capsys)
    assert code == 2 and message in err
    assert err.strip().count("\n") == 0 and "Traceback" not in err


def test_campaign_safety_cbf_wraps_every_controller(tmp_path, capsys):
    code, _, _ = run(["campaign", "exp1", "--n", "2", "--t-final", "1", "--controllers",
                      "pd,smc", "--safety", "cbf", "--out", str(tmp_path / "c")], capsys)
    assert code == 0
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert set(summary["controllers"]) == {"pd+cbf", "smc+cbf"}
