"""The README's commands and CI agree."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _code_blocks(text: str) -> list[str]:
    return re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S)


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = [b.strip() for b in _code_blocks(readme)]
    run_cmd, test_cmd = blocks[0], blocks[1]
    assert run_cmd == "python -m pip install -e . && antiswing simulate exp1 --out results/"
    assert test_cmd == 'python -m pip install -e ".[test]" && python -m pytest'
    ci = (ROOT / ".ci" / "run").read_text()
    lines = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.startswith("#")]
    # the README's test command, verbatim, is the last thing CI runs
    assert lines[-1] == test_cmd


def test_every_json_key_of_simulate_is_documented():
    from antiswing.metrics import METRIC_KEYS

    readme = (ROOT / "README.md").read_text()
    for key in (*METRIC_KEYS, "status", "message", "scenario", "controller", "mode", "guard"):
        assert f"`{key}`" in readme, key


def test_every_metric_has_a_unit():
    """units.METRIC_UNITS covers every metric (the CLI's table and the campaign summary's
    headings take their units from it) and nothing else."""
    from antiswing.metrics import METRIC_KEYS
    from antiswing.units import METRIC_UNITS

    assert set(METRIC_UNITS) == set(METRIC_KEYS)
    for key in METRIC_KEYS:
        if key.endswith("_mm"):
            assert METRIC_UNITS[key] == "mm", key
        if key.endswith("_deg"):
            assert METRIC_UNITS[key] == "deg", key
        if key.endswith("_time") or key in ("guard_first_intervention",
                                             "sway_settling_after_release"):
            assert METRIC_UNITS[key] == "s", key


def test_constraints_pin_every_core_dependency():
    pins = {ln.split("==")[0].lower() for ln in (ROOT / "constraints.txt").read_text().splitlines()
            if "==" in ln}
    for dep in ("numpy", "scipy", "numba", "llvmlite", "matplotlib", "pydantic", "rich",
                "pillow", "pytest", "hypothesis", "pyarrow", "dask", "distributed", "control",
                "ruff"):
        assert dep in pins, dep
