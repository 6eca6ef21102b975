"""The Gymnasium environment antiswing/Crane-v0 and the GuardWrapper."""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import antiswing as asw  # noqa: E402
import antiswing.gym as ag  # noqa: E402

SHORT = {"simulation.t_final": 0.3}


def _check_env_warnings(env) -> list[str]:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


def test_check_env_passes_with_noise_jitter_and_delays():
    env = gymnasium.make(ag.ENV_ID, overrides={**SHORT, "sensors.angle_noise_deg": 0.1,
                                               "timing.jitter": 2e-4, "drive.delay": 0.002,
                                               "drive.force_limit": 30.0})
    msgs = _check_env_warnings(env.unwrapped)
    # the one remark: a force in newtons is not the [-1, 1] box some libraries prefer
    assert all("symmetric and normalized" in m for m in msgs), msgs
    assert env.unwrapped.action_space.high[0] == 30.0  # the drive's limit
    normalized = gymnasium.make(ag.ENV_ID, overrides=SHORT, normalize_action=True)
    assert _check_env_warnings(normalized.unwrapped) == []
    assert normalized.unwrapped.force_limit == ag.DEFAULT_FORCE_LIMIT


def _episode(env, action, seed):
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "true": [info["true_state"]], "reward": [], "term": [], "trunc": []}
    while True:
        obs, r, term, trunc, info = env.step(np.array([action]))
        out["obs"].append(obs)
        out["true"].append(info["true_state"])
        out["reward"].append(r)
        out["term"].append(term)
        out["trunc"].append(trunc)
        if term or trunc:
            out["info"] = info
            return {k: (np.array(v) if k != "info" else v) for k, v in out.items()}


def test_terminates_exactly_when_x_reaches_the_rail_limit():
    # substeps = 1 and no jitter: the integration nodes are the sampling instants, so the
    # first node with |x| >= chi is the first observation with it
    env = ag.CraneEnv(overrides={"simulation.t_final": 3.0})
    ep = _episode(env, env.force_limit, seed=0)
    chi = env.crane.limit
    x = ep["true"][:, 0]
    n = len(ep["reward"])
    assert ep["term"][-1] and not ep["trunc"][-1] and not ep["term"][:-1].any()
    assert abs(x[n]) >= chi > np.abs(x[:n]).max()
    assert env.crane.status == "ok"  # the run itself goes on past chi; the episode ends
    # the accumulator takes the instant's node in when the next command is applied
    assert not env.crane.violated
    env.crane.step(0.0)
    assert env.crane.violated and env.crane.metrics["first_crossing_time"] == pytest.approx(
        n * env.crane.control_period, abs=1e-12)
    # the last reward carries the penalty: the largest per-instant cost for every instant
    # left, so leaving the rail never pays
    w = env.reward_weights
    c_max = (w["position"] * (chi + abs(env.crane.target)) ** 2
             + w["swing"] * math.radians(90.0) ** 2 + w["force"] * env.force_limit ** 2)
    base = env.reward(ep["true"][n], env.force_limit)
    left = env.crane.n_periods - n
    assert left > 0
    assert ep["reward"][-1] == pytest.approx(base - c_max * left, rel=1e-12)


def test_truncates_at_t_final_after_one_step_per_control_period():
    env = ag.CraneEnv(overrides=SHORT)
    ep = _episode(env, 0.0, seed=0)
    assert len(ep["reward"]) == env.crane.n_periods == 300
    assert ep["trunc"][-1] and not ep["trunc"][:-1].any() and not ep["term"].any()
    assert ep["info"]["time"] == pytest.approx(0.3, abs=1e-12)
    with pytest.raises(asw.InputError, match="reset"):
        env.step(np.array([0.0]))
    # action_repeat holds one action for several instants: a tenth of the steps
    env10 = ag.CraneEnv(overrides=SHORT, action_repeat=10)
    assert len(_episode(env10, 0.0, seed=0)["reward"]) == 30


def test_reward_formula_at_a_known_state():
    env = ag.CraneEnv(overrides=SHORT, reward_weights={"position": 2.0, "swing": 3.0,
                                                       "force": 0.5})
    env.reset(seed=0)
    x_f = env.crane.target
    state = np.array([x_f - 0.1, 0.7, 0.2, -1.0])
    assert env.reward(state, 4.0) == pytest.approx(-(2.0 * 0.01 + 3.0 * 0.04 + 0.5 * 16.0),
                                                   rel=1e-14)
    # the step's reward is that formula at the true state it arrives at
    obs, r, *_, info = env.step(np.array([4.0]))
    st = info["true_state"]
    expected = -(2.0 * (st[0] - x_f) ** 2 + 3.0 * st[2] ** 2 + 0.5 * 16.0)
    assert r == pytest.approx(expected, rel=1e-14)
    # actions beyond the box are clipped to the drive limit (reward sees the clipped force)
    env.reset(seed=0)
    *_, info_clip = env.step(np.array([1e6]))
    r_clip = env.reward(info_clip["true_state"], env.force_limit)
    env.reset(seed=0)
    _, r_max, *_ = env.step(np.array([env.force_limit]))
    assert r_max == r_clip
    custom = ag.CraneEnv(overrides=SHORT, reward_fn=lambda e, o, f, s: -abs(f))
    custom.reset(seed=0)
    assert custom.step(np.array([-7.5]))[1] == -7.5
    with pytest.raises(asw.InputError, match="reward_weights key 'speed'"):
        ag.CraneEnv(overrides=SHORT, reward_weights={"speed": 1.0})


def test_same_seed_same_episode_other_seed_other_noise():
    env = ag.CraneEnv(overrides={**SHORT, "sensors.angle_noise_deg": 0.1,
                                 "timing.jitter": 2e-4})
    a = _episode(env, 1.0, seed=42)
    b = _episode(env, 1.0, seed=42)
    for key in ("obs", "true", "reward"):
        np.testing.assert_array_equal(a[key], b[key])
    c = _episode(env, 1.0, seed=43)
    assert not np.array_equal(a["obs"][:, 2], c["obs"][:, 2])
    # a measured angle differs from the true one by the noise (sigma 0.1 deg)
    err = a["obs"][:, 2] - a["true"][:, 2]
    assert 0.05 < math.degrees(err.std()) < 0.15


def test_domain_randomisation_uses_the_campaign_syntax():
    env = ag.CraneEnv(overrides=SHORT, vary=("plant.payload_mass=0.5:2",
                                             "simulation.substeps=1:3"))
    masses, subs = [], []
    env.reset(seed=5)
    for _ in range(6):
        env.reset()
        masses.append(env.crane.scenario.plant.payload_mass)
        subs.append(env.crane.scenario.simulation.substeps)
    assert all(0.5 <= m < 2.0 for m in masses) and len(set(masses)) == 6
    assert set(subs) <= {1, 2, 3} and all(isinstance(s, int) for s in subs)
    env.reset(seed=5)
    env.reset()
    assert env.crane.scenario.plant.payload_mass == masses[0]  # seeded from np_random
    with pytest.raises(asw.InputError, match=r"--vary 'plant\.payload_mass=2:1': LO must be < HI"):
        ag.CraneEnv(overrides=SHORT, vary=("plant.payload_mass=2:1",))
    with pytest.raises(asw.InputError, match="plant.nope"):
        ag.CraneEnv(overrides=SHORT, vary=("plant.nope=0:1",))


def test_guard_wrapper_shields_a_reckless_agent_and_counts_interventions():
    ov = {"simulation.t_final": 3.0}
    bare = ag.CraneEnv(overrides=ov)
    assert _episode(bare, bare.force_limit, seed=0)["term"][-1]  # pushes off the rail
    env = ag.GuardWrapper(ag.CraneEnv(overrides=ov))
    obs, info = env.reset(seed=0)
    assert info["guard_interventions"] == 0 and info["guard_intervened"] is False
    steps = interventions = 0
    while True:
        obs, r, term, trunc, info = env.step(np.array([env.unwrapped.force_limit]))
        steps += 1
        interventions += info["guard_intervened"]
        if term or trunc:
            break
    assert trunc and not term  # the shielded episode runs to t_final on the rail
    crane = env.unwrapped.crane
    assert not crane.violated
    assert info["guard_interventions"] == crane.guard_interventions > 0
    assert info["metrics"]["guard_interventions"] == crane.guard_interventions
    assert 0 < interventions <= info["guard_interventions"]
    assert steps == crane.n_periods


def test_readme_gymnasium_example_runs():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text[text.index("## Step the crane yourself"):]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    code = blocks[0]
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the README's own code
    assert scope["crane"].done and scope["crane"].status == "ok"
    assert scope["terminated"] or scope["truncated"]


def _assert_vector_equals_scalars(vec, scalars, seed: int, force: float, rng_seed: int,
                                  steps: int = 60) -> np.ndarray:
    """Reset ``vec`` with ``seed`` and scalar i with ``seed + i``, step both ``steps``
    times with the same random forces in [-force, force] (NEXT_STEP autoreset: the step
    after an episode's end resets the scalar env, reward 0) and assert every observation,
    reward, termination and truncation equal, bit for bit, and two autoresets per crane
    (25 steps an episode).  Returns the vector observations, (steps, n, n_obs)."""
    n = len(scalars)
    obs_v, _ = vec.reset(seed=seed)
    obs_s = [env.reset(seed=seed + i)[0] for i, env in enumerate(scalars)]
    np.testing.assert_array_equal(obs_v, np.array(obs_s))
    rng = np.random.default_rng(rng_seed)
    ended = [False] * n
    n_ended = 0
    seen = []
    for _ in range(steps):
        actions = rng.uniform(-force, force, size=(n, 1))
        obs_v, rew_v, term_v, trunc_v, _ = vec.step(actions)
        seen.append(obs_v)
        for i, env in enumerate(scalars):
            if ended[i]:
                o, r, te, tr = env.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = env.step(actions[i])
            ended[i] = te or tr
            n_ended += ended[i]
            np.testing.assert_array_equal(obs_v[i], o)
            assert rew_v[i] == r and term_v[i] == te and trunc_v[i] == tr
    assert n_ended == 2 * n
    return np.array(seen)


def test_vector_env_equals_scalar_envs_bit_for_bit_with_autoreset():
    kw = {"overrides": {"simulation.t_final": 0.05, "sensors.angle_noise_deg": 0.1,
                        "timing.jitter": 2e-4, "drive.lag": 0.003},
          "vary": ("plant.payload_mass=0.5:2",), "action_repeat": 2}
    n = 3
    vec = ag.VectorCraneEnv(n, **kw)
    scalars = [ag.CraneEnv(**kw) for _ in range(n)]
    _assert_vector_equals_scalars(vec, scalars, seed=10, force=50.0, rng_seed=0)
    assert vec.single_action_space == scalars[0].action_space
    with pytest.raises(asw.InputError, match="simulation.t_final: cannot be varied"):
        ag.VectorCraneEnv(2, vary=("simulation.t_final=1:2",))


def test_hoisting_crane_env_observes_the_encoders_rope_and_replays_a_run():
    """CraneEnv on transport-lower (the rope 0.4 -> 0.9 m while the trolley moves): the
    observation is the trolley's measurement and the hoist encoder's rope length (5
    values), the checker passes, and acting with the adaptive run's commands walks the
    run's own trajectory: at every step the fifth value is the rope the run recorded and
    ``info["true_rope"]`` its (l, ldot), bit for bit."""
    ov = {"simulation.t_final": 1.0, "hoist.encoder_resolution": 1e-4}
    env = ag.CraneEnv("transport-lower", overrides=ov)
    assert env.hoisting and env.observation_space.shape == (5,)
    made = gymnasium.make(ag.ENV_ID, scenario="transport-lower", overrides=ov,
                          normalize_action=True)
    assert _check_env_warnings(made.unwrapped) == []
    res = asw.load_scenario("transport-lower", ov).simulate("adaptive")
    cmd, tel = res.telemetry["command"], res.telemetry
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,) and obs[4] == tel["rope_length_measured"][0] == 0.4
    k, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.array([cmd[k]]))
        k += 1
        done = terminated or truncated
        assert obs[4] == tel["rope_length_measured"][k]
        np.testing.assert_array_equal(info["true_rope"],
                                      [tel["rope_length"][k], tel["rope_rate"][k]])
        np.testing.assert_array_equal(info["true_state"], res.state[k])
    assert truncated and k == res.time.size - 1


def test_vector_env_on_the_hoisting_crane_equals_scalar_envs_bit_for_bit():
    """VectorCraneEnv on transport-lower (run_crane_steps: the one loop with the hoist, in
    parallel over cranes): with noise, jitter, a hoist encoder and drive lag, the hoist's
    speed varied per episode and two autoresets per crane, its observations (5 values:
    the encoder's rope last), rewards, terminations and truncations equal n scalar
    CraneEnvs seeded seed + i, bit for bit; the hoist drive's delay cannot be varied
    across the cranes of one call."""
    kw = {"scenario": "transport-lower",
          "overrides": {"simulation.t_final": 0.05, "sensors.angle_noise_deg": 0.1,
                        "timing.jitter": 2e-4, "hoist.encoder_resolution": 1e-4,
                        "hoist.drive_lag": 0.004},
          "vary": ("hoist.speed=0.1:0.6", "plant.payload_mass=0.5:2"), "action_repeat": 2}
    n = 3
    vec = ag.VectorCraneEnv(n, **kw)
    scalars = [ag.CraneEnv(**kw) for _ in range(n)]
    seen = _assert_vector_equals_scalars(vec, scalars, seed=4, force=30.0, rng_seed=1)
    assert seen.shape == (60, n, 5) and vec.single_observation_space.shape == (5,)
    ropes = seen[:, :, 4]
    # the rope moved: the reference's 1 m/s^2 start lowers it ~1.2 mm in 50 ms, a dozen of
    # the encoder's 0.1 mm counts
    assert np.all(ropes.max(axis=0) - ropes.min(axis=0) > 5e-4)
    with pytest.raises(asw.InputError, match=r"hoist.drive_delay: cannot be varied"):
        ag.VectorCraneEnv(2, "transport-lower", vary=("hoist.drive_delay=0:0.01",))
