"""`antiswing reproduce`: regression pins of the reproduction, the physical facts behind
them, and the command end to end on a short horizon.

The pinned numbers are regression pins produced by this code (bundled ``exp1``: f_r0 =
4.4 N, k_r = -0.5 N s^2/m^2), NOT the paper's Table 1 (0.298 m / 2.4 deg, 0.302 / 3.1,
0.296 / 2.9).  Tolerances follow from the integrators: the sampled loop is deterministic
(fixed-step RK4, pinned numpy/numba), so 1e-9 relative; continuous mode runs DOP853 at
rtol = 1e-10, so 1e-6 relative.  A change that moves them must fail here and be explained.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from PIL import Image

from antiswing import closed_loop_eigenvalues
from antiswing.cli import main
from antiswing.controllers.active import ActiveGains, lqr_gains
from antiswing.params import ModelParams
from antiswing.plotting import DPI
from antiswing.reproduce import (
    CSV_COLUMNS,
    PAPER_TABLE1,
    Case,
    reproduction_cases,
    run_case,
)
from antiswing.scenario import load_scenario

SAMPLED_REL = 1e-9
CONTINUOUS_REL = 1e-6

# (max_x [m], max_abs_theta_deg [deg], final_error [m]) -- regression pins, not the paper.
PINS = {
    ("adaptive", "sampled"): (0.18243310685811084, 5.56107746492038, -0.11756689314188914),
    ("active", "sampled"): (-0.09708607917410896, 0.38073635975979864, -0.39708607917410893),
    ("smc", "sampled"): (0.26472361876083, 2.9408441498466398, -0.035276381239169985),
    ("adaptive", "continuous"): (0.1824060608457603, 5.55461704604456, -0.11759393915423969),
}


@pytest.fixture(scope="module")
def runs():
    """The pinned runs of exp1 (full 15 s horizon)."""
    return {key: run_case(Case("exp1", *key)) for key in PINS}


@pytest.mark.parametrize("key", list(PINS))
def test_reproduction_pins(runs, key):
    m = runs[key].metrics
    rel = SAMPLED_REL if key[1] == "sampled" else CONTINUOUS_REL
    max_x, max_th, fe = PINS[key]
    assert m["max_x"] == pytest.approx(max_x, rel=rel, abs=0)
    assert m["max_abs_theta_deg"] == pytest.approx(max_th, rel=rel, abs=0)
    assert m["final_error"] == pytest.approx(fe, rel=rel, abs=0)
    assert runs[key].status == "ok"


def test_default_friction_physics(runs):
    """What the pins mean: with f_r0 = 4.4 N no method reaches the target in 15 s, none
    leaves the rail, and the sampled and continuous adaptive runs agree to 0.1 mm."""
    for (kind, mode), r in runs.items():
        m = r.metrics
        assert not m["violated"] and m["upper_margin"] > 0.03, (kind, mode)
        assert m["final_error"] < -0.03, (kind, mode)  # short of x_f by > 3 cm
        assert m["settling_time"] is None and m["arrival_time"] is None
    a_s, a_c = runs[("adaptive", "sampled")], runs[("adaptive", "continuous")]
    assert abs(a_s.metrics["max_x"] - a_c.metrics["max_x"]) < 1e-4
    # still creeping at t = 15 s: the tanh friction is a 440 N s/m drag near standstill
    xdot_end = a_s.state[-1, 1]
    assert 1e-3 < xdot_end < 1e-2
    # the active law's largest force is its first: k1 |e_x| = 4.90 N (about f_r0) minus
    # the rail term of (45) at x_i = -0.3 m, which pushes *outwards* there (finding 3)
    rail_term_start = (0.3 / 0.302) ** 81 * 0.6
    assert runs[("active", "sampled")].metrics["max_abs_force"] == pytest.approx(
        8.1650 * 0.6 - rail_term_start, rel=1e-12)


def test_continuous_adaptive_certificate_and_estimates(runs):
    """(17): V(t) = V(0) + integral of its right side, V never increases; (12): the
    friction estimates move one way only (f_r0_hat down, k_r_hat up)."""
    r = runs[("adaptive", "continuous")]
    V = r.telemetry["lyapunov"]
    cert = r.telemetry["certificate_integral"]
    assert np.max(np.abs(V - V[0] - cert)) < 1e-8
    assert np.max(np.diff(V)) < 1e-9
    f_hat = r.telemetry["omega_hat_f_r0"]
    k_hat = r.telemetry["omega_hat_k_r"]
    assert np.all(np.diff(f_hat) <= 1e-15) and f_hat[-1] < -0.05  # truth +4.4 N
    assert np.all(np.diff(k_hat) >= -1e-15) and k_hat[-1] > 0.0  # truth -0.5


def test_frictionless_barrier_sampled_vs_continuous():
    """f_r0 = 0: the continuous law is stopped by the barrier nanometres before chi with
    a force of ~1e7 N (Theorem 1 holds); the 1 kHz sampled loop steps over it."""
    cont = run_case(Case("exp1", "adaptive", "continuous", "fr0-0"))
    samp = run_case(Case("exp1", "adaptive", "sampled", "fr0-0"))
    mc, ms = cont.metrics, samp.metrics
    assert not mc["violated"]
    assert 0 < mc["upper_margin"] < 1e-6
    assert mc["max_abs_force"] > 1e6
    assert ms["violated"] and ms["max_x"] > 0.33 and ms["time_outside"] > 2.0
    assert ms["max_abs_force"] < 1e3
    # both reach the 4 mm band within ~2 s
    assert mc["arrival_time"] < 2.5 and ms["arrival_time"] < 2.5


def test_smc_never_leaves_rail_in_model():
    """Table 1 has SMC at max x = 0.302 m (the limit); in this model it approaches x_f from
    below and never exceeds it, in both modes, with and without Coulomb friction."""
    for mode in ("sampled", "continuous"):
        for variant in ("default", "fr0-0"):
            m = run_case(Case("exp1", "smc", mode, variant)).metrics
            assert not m["violated"]
            assert m["max_x"] <= 0.3 + 1e-9


def test_printed_active_law_is_unstable():
    """(45) as printed (+k3 theta + k4 thetadot): a complex pair ~0.40 +- 3.49j (M = 7 kg);
    the LQR law u = -K X is stable; and in simulation (f_r0 = 0) the printed law diverges."""
    model = ModelParams()
    printed = closed_loop_eigenvalues(model, ActiveGains(form="printed"))
    lqr = closed_loop_eigenvalues(model, ActiveGains(form="lqr"))
    assert max(printed.real) == pytest.approx(0.4015, abs=1e-3)
    assert max(abs(printed.imag)) == pytest.approx(3.4947, abs=1e-3)
    assert max(lqr.real) < -0.6
    r = load_scenario("exp1", {"controller.active.form": "printed",
                               "friction.static": 0.0}).simulate("active", record=False)
    assert r.status == "diverged"
    # the published gains come from M = 5 kg, not the stated 7 kg
    K5, _ = lqr_gains(ModelParams(trolley_mass=5.0), [10, 20, 150, 0], 0.15)
    np.testing.assert_allclose(K5, [8.1650, 16.2601, -19.8502, -4.2079], atol=6e-5)


def test_cases_cover_both_experiments():
    cases = reproduction_cases(("sampled",))
    assert {(c.scenario, c.controller) for c in cases if c.variant == "default"} == {
        ("exp1", "adaptive"), ("exp1", "active"), ("exp1", "smc"),
        ("exp2-case1", "adaptive"), ("exp2-case2", "adaptive"), ("exp2-case3", "adaptive")}
    assert len({c.stem for c in cases}) == len(cases)


def _png_size(path):
    with Image.open(path) as im:
        return im.size


def test_reproduce_end_to_end(tmp_path, capsys):
    out = tmp_path / "rep"
    rc = main(["reproduce", "--out", str(out), "--mode", "sampled", "--t-final", "2"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    assert set(summary) == {"paper", "settings", "table1", "runs", "files", "index"}
    assert summary["settings"]["modes"] == ["sampled"] and summary["settings"]["t_final"] == 2
    assert summary["paper"]["table1"] == PAPER_TABLE1
    # every promised file exists; every PNG is a real image of the figure's size
    cases = reproduction_cases(("sampled",))
    stems = {c.stem for c in cases}
    expected = ({f"{s}.png" for s in stems}
                | {f"{c.stem}_{k}.png" for c in cases if c.controller == "adaptive"
                   for k in ("omega_hat", "lyapunov")}
                | {"exp1_overlay_sampled.png", "exp1-fr0-0_overlay_sampled.png",
                   "table1.csv", "table1.md", "index.md", "summary.json"}
                | {f"trajectories/{s}.npz" for s in stems})
    assert set(summary["files"]) == expected
    assert {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} == expected
    # the index names every file once, and the paper's figure of each run's figure
    index = {e["file"]: e for e in summary["index"]}
    assert set(index) == expected and len(summary["index"]) == len(expected)
    assert index["exp1_adaptive_sampled.png"]["paper"] == "Fig. 2"
    assert index["exp1_smc_sampled.png"]["paper"] == "Fig. 3"
    assert index["exp1_active_sampled.png"]["paper"] == "Fig. 4"
    assert index["exp2-case3_adaptive_sampled.png"]["paper"] == "Fig. 7"
    md_index = (out / "index.md").read_text()
    assert all(f"`{name}`" in md_index for name in expected)
    # the trajectories are the runs' data: same length as the run, same final x as the table
    for c in cases:
        with np.load(out / "trajectories" / f"{c.stem}.npz") as z:
            assert z["time"][-1] == pytest.approx(2.0, abs=1e-9)
            assert float(np.max(z["x"])) == next(
                r["metrics"]["max_x"] for r in summary["runs"] if r["key"] == c.stem)
    for name in expected:
        p = out / name
        assert p.stat().st_size > 1000, name
        if name.endswith(".png") and "/" not in name:
            w, h = _png_size(p)
            if name.endswith(("_omega_hat.png",)):
                assert (w, h) == (10 * DPI, round(7.6 * DPI)), name
            elif name.endswith("_lyapunov.png"):
                assert (w, h) == (9 * DPI, 8 * DPI), name
            else:
                assert (w, h) == (9 * DPI, round((2.45 * 4 + 0.6) * DPI)), name
    # table1.csv: header with units, one row per run, numbers equal to summary.json
    with open(out / "table1.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [h for _, h in CSV_COLUMNS]
    assert rows[0][:8] == ["experiment", "scenario", "variant", "f_r0_N", "method", "mode",
                           "paper_max_x_m", "max_x_m"]
    assert len(rows) == 1 + len(cases)
    by_key = {(r[1], r[2], r[4]): r for r in rows[1:]}
    for run in summary["runs"]:
        row = by_key[(run["scenario"], run["variant"], run["method"])]
        assert float(row[7]) == run["metrics"]["max_x"]
        if run["paper"]:
            assert float(row[6]) == run["paper"]["max_x"]
        if run["method"] == "adaptive":
            assert set(run["adaptive"]["omega_hat_final"]) == {"mg", "ml", "m", "d_over_l",
                                                                 "f_r0", "k_r"}
            assert run["adaptive"]["omega_true"]["f_r0"] == float(row[3])
    md = (out / "table1.md").read_text()
    for paper in PAPER_TABLE1.values():
        assert f"| {paper['max_x']:.3f} |" in md and f"| {paper['max_abs_theta_deg']:.1f} |" in md
    assert "Experiment 2" in md
    printed = capsys.readouterr().out
    assert "Table 1 of the paper (hardware) beside this model (simulation), sampled mode" \
        in printed
    assert "Not a reproduction of the paper's numbers" in printed
    assert "0.298 → 0.0" in printed  # adaptive after 2 s: paper vs ours
    # the runs were shortened to 2 s, and their numbers are finite where they exist
    for run in summary["runs"]:
        assert run["status"] == "ok"
        assert all(v is None or isinstance(v, bool) or math.isfinite(v)
                   for v in run["metrics"].values())


def test_reproduce_rejects_bad_mode(tmp_path):
    from antiswing.errors import InputError
    from antiswing.reproduce import run_reproduce

    with pytest.raises(InputError, match="--mode"):
        run_reproduce(tmp_path, mode="digital")
