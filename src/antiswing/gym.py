"""The Gymnasium environment ``antiswing/Crane-v0`` (registered on ``import antiswing.gym``).

The environment is the stepping API (:class:`antiswing.stepping.Crane`), that is, the
compiled sampled loop every simulation runs, with its sensors, drive, timing, disturbances
and (optionally) the rail guard:

* **observation**: what the sensors give at the sampling instant, ``(x [m], xdot [m/s],
  theta [rad], thetadot [rad/s])`` as measured (float64; the true state with the
  scenario's sensors ideal); on the hoisting crane (``[hoist] present = true``) a fifth
  value, the hoist encoder's rope length ``l_m`` [m] (the rope moves under the hoist's
  own loop, or the operator's stick; the agent commands the trolley);
* **action**: the force command [N], a ``Box(-F_max, F_max, (1,))`` where F_max is the
  drive's ``force_limit`` (else the guard's, else the ``force_limit`` argument); actions
  outside are clipped to it.  ``normalize_action=True`` makes it ``Box(-1, 1)`` (the
  force is ``F_max`` times the action), as many RL libraries prefer.  It is held for
  ``action_repeat`` sampling instants;
* **reward** (default, per step, on the true state at the next instant)::

      r = -(w_position (x - x_f)^2 + w_swing theta^2 + w_force F^2)

  with ``reward_weights = {"position": 1.0 [1/m^2], "swing": 1.0 [1/rad^2],
  "force": 1e-4 [1/N^2]}`` (any subset can be given); at termination the step also gets
  ``-c_max * remaining``: the largest per-instant cost the rail allows, ``c_max =
  w_position (chi + |x_f|)^2 + w_swing max_swing^2 + w_force F_max^2``, times the
  instants left, so that ending the episode by leaving the rail never pays.  Pass
  ``reward_fn(env, obs, action, true_state) -> float`` to replace it;
* **termination**: the trolley reached the rail limit (``|x| >= chi`` at any integration
  node, the metric ``violated``) or the run stopped (hard stop, swing limit, non-finite
  state);
* **truncation**: the sampling instant at ``t_final`` was reached;
* **seeding**: ``reset(seed=...)`` seeds ``self.np_random`` (Gymnasium's convention); each
  episode's digital noise (sensor noise, jitter) is seeded from it, as are the
  domain-randomised scenario values;
* **domain randomisation**: ``vary=("plant.payload_mass=0.5:2", ...)``, the
  ``section.key=lo:hi`` syntax of ``campaign --vary`` (its parser and checks), drawn
  uniformly per episode (integer keys among lo..hi).

``info`` holds ``time`` [s], ``true_state``, ``status``, ``guard_interventions``, on the
hoisting crane ``true_rope`` (l [m], ldot [m/s]), and, at the end of an episode, the run's ``metrics`` (up to the last instant: the loop takes an
instant's own integration node into the metrics when the next command is applied).

:class:`GuardWrapper` puts the rail guard (docs/GUARD.md) between any agent and the crane:
it switches on the scenario's ``[guard]`` (the same compiled guard as every guarded run)
and reports in ``info`` how often it changed the agent's command.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .errors import InputError, short_repr
from .loop import EW_K, EW_LM, EW_PHASE, EW_S_K, EW_STATUS, EW_X, EW_XM
from .metrics import M_G_INTERVENTIONS, M_VIOLATED, N_METRICS
from .stepping import Crane

ENV_ID = "antiswing/Crane-v0"

#: Default reward weights: position [1/m^2], swing [1/rad^2], force [1/N^2].
DEFAULT_REWARD_WEIGHTS = {"position": 1.0, "swing": 1.0, "force": 1e-4}

#: Action bound used when neither the drive nor the guard has a force limit [N].
DEFAULT_FORCE_LIMIT = 50.0


def _scenario(scenario, overrides):
    from .scenario import Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return scenario.with_overrides(overrides) if overrides else scenario
    return load_scenario(scenario, overrides)


class CraneEnv(gymnasium.Env):
    """The crane on a limited rail as a Gymnasium environment (see the module docstring).

    Parameters
    ----------
    scenario : Scenario, str or path
        Bundled scenario name (default ``"exp1"``) or TOML path; sampled mode.
    overrides : dict, optional
        Dotted scenario keys to values (as ``--set``), e.g. ``{"simulation.t_final": 5,
        "simulation.control_period": 0.01}``.
    vary : sequence of str, optional
        Domain randomisation, ``"section.key=lo:hi"`` each (as ``campaign --vary``).
    reward_weights : dict, optional
        ``position``, ``swing``, ``force`` weights of the default reward.
    reward_fn : callable, optional
        ``reward_fn(env, obs, action, true_state) -> float`` replacing the default reward
        (no termination penalty is added then).
    force_limit : float, optional
        Action bound [N] when the scenario has no drive or guard force limit.
    action_repeat : int
        Sampling instants each action is held for (1: one control period per step).
    normalize_action : bool
        Actions in [-1, 1] (times F_max) instead of newtons.
    guard : bool
        Switch on the scenario's rail guard (:class:`GuardWrapper` does this).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario="exp1", overrides: dict | None = None, vary=(),
                 reward_weights: dict | None = None, reward_fn=None,
                 force_limit: float | None = None, action_repeat: int = 1,
                 guard: bool = False, normalize_action: bool = False,
                 render_mode=None) -> None:
        if render_mode is not None:
            raise InputError(f"CraneEnv: render_mode = {short_repr(render_mode)}: no render "
                             "modes (use antiswing.plot on a recorded run)")
        base = _scenario(scenario, overrides)
        if guard and not base.guard.enabled:
            ov = {"guard.enabled": True}
            if base.guard.force_limit is None and base.drive.force_limit is None:
                ov["guard.force_limit"] = DEFAULT_FORCE_LIMIT if force_limit is None \
                    else force_limit
            base = base.with_overrides(ov)
        self.base_scenario = base
        from .campaign import _parse_vary

        self.vary = _parse_vary(tuple(vary), base) if vary else ()
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        for key, value in (reward_weights or {}).items():
            if key not in DEFAULT_REWARD_WEIGHTS:
                raise InputError(f"CraneEnv: reward_weights key {short_repr(key)}: must be one "
                                 f"of {', '.join(DEFAULT_REWARD_WEIGHTS)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value >= 0):
                raise InputError(f"CraneEnv: reward_weights[{key!r}] = {short_repr(value)}: "
                                 "must be a finite number >= 0")
            weights[key] = float(value)
        self.reward_weights = weights
        self.reward_fn = reward_fn
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, int) or not (
                1 <= action_repeat <= 1_000_000):
            raise InputError(f"CraneEnv: action_repeat = {short_repr(action_repeat)}: must be "
                             "an integer in [1, 1e6]")
        self.action_repeat = action_repeat
        self.crane = Crane(base)
        f_max = self.crane.force_limit
        if f_max is None:
            f_max = DEFAULT_FORCE_LIMIT if force_limit is None else force_limit
        if isinstance(f_max, bool) or not isinstance(f_max, (int, float)) or not (
                math.isfinite(f_max) and f_max > 0):
            raise InputError(f"CraneEnv: force_limit = {short_repr(f_max)}: must be a finite "
                             "number > 0 [N]")
        self.force_limit = float(f_max)
        big = np.finfo(np.float64).max
        # x is measured before the run stops at the hard stop (plus half an encoder count
        # and the largest range a varied rail can have); rates and the noisy angle have no
        # physical bound the sensors respect
        x_hi = max([self.crane.hard_stop, *self._range_hard_stop()]) + \
            base.sensors.encoder_resolution
        low, high = [-x_hi, -big, -big, -big], [x_hi, big, big, big]
        self.hoisting = self.crane.hoisting
        if self.hoisting:  # the encoder's reading of the rope (noise: no tighter bound)
            low.append(-big)
            high.append(big)
        self.observation_space = spaces.Box(low=np.array(low), high=np.array(high),
                                            dtype=np.float64)
        self.normalize_action = bool(normalize_action)
        a_max = 1.0 if self.normalize_action else self.force_limit
        self.action_space = spaces.Box(low=-a_max, high=a_max, shape=(1,), dtype=np.float64)
        self._episode_over = True

    def _range_hard_stop(self) -> list[float]:
        out = []
        for v in self.vary:
            if v.key.startswith("rail."):
                for c in (v.low, v.high):
                    try:
                        sc = self.base_scenario.with_overrides(
                            {v.key: int(c) if v.integer else c})
                        out.append(sc.rail.stop)
                    except InputError:
                        pass
        return out

    # -- episodes ---------------------------------------------------------------------------
    def _draw_scenario(self, rng=None):
        if not self.vary:
            return self.base_scenario
        rng = self.np_random if rng is None else rng
        ov = {}
        for v in self.vary:
            if v.integer:
                ov[v.key] = int(rng.integers(int(v.low), int(v.high) + 1))
            else:
                ov[v.key] = float(rng.uniform(v.low, v.high))
        return self.base_scenario.with_overrides(ov)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: returns ``(observation, info)``."""
        super().reset(seed=seed)
        sc = self._draw_scenario()
        if sc is not self.crane.scenario:
            self.crane = Crane(sc)
        run_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs = self._observe(self.crane.reset(seed=run_seed))
        self._episode_over = False
        return obs, self._info()

    def _observe(self, measured: np.ndarray) -> np.ndarray:
        if self.hoisting:
            return np.append(measured, self.crane.rope_length)
        return measured

    def _info(self) -> dict:
        c = self.crane
        info = {"time": c.time, "true_state": c.true_state, "status": c.status,
                "guard_interventions": c.guard_interventions}
        if self.hoisting:
            info["true_rope"] = c.true_rope
        if self._episode_over:
            info["metrics"] = c.metrics
        return info

    def _cost_max(self, pr=None) -> float:
        """The largest cost of one instant on the rail for the packed run ``pr``."""
        w = self.reward_weights
        pr = self.crane._packed if pr is None else pr
        e = pr.chi + abs(pr.x_f)
        return (w["position"] * (e * e) + w["swing"] * (pr.max_swing * pr.max_swing)
                + w["force"] * (self.force_limit * self.force_limit))

    def reward(self, true_state: np.ndarray, force: float) -> float:
        """The default reward at ``true_state`` for the command ``force`` [N] (no
        termination penalty): ``-(w_position (x - x_f)^2 + w_swing theta^2 + w_force
        F^2)``."""
        w = self.reward_weights
        e = float(true_state[0]) - self.crane.target
        th = float(true_state[2])
        f = float(force)
        return -(w["position"] * (e * e) + w["swing"] * (th * th) + w["force"] * (f * f))

    def step(self, action):
        """Apply the force ``action`` [N] (or [F_max] when normalised; clipped to the
        action space); returns
        ``(observation, reward, terminated, truncated, info)``."""
        if self._episode_over:
            raise InputError("CraneEnv.step: the episode has ended; call reset()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.size != 1 or not np.isfinite(a[0]):
            raise InputError(f"CraneEnv.step: action = {short_repr(action)}: must be one "
                             "finite force [N]")
        force = float(a[0]) * self.force_limit if self.normalize_action else float(a[0])
        force = min(self.force_limit, max(-self.force_limit, force))
        c = self.crane
        reward = 0.0
        terminated = truncated = False
        obs = c.observation
        for _ in range(self.action_repeat):
            obs = c.step(force)
            st = c.true_state
            if self.reward_fn is None:
                reward += self.reward(st, force)
            # the accumulator has been fed every node before this instant; the node at
            # the instant itself is fed when the next command is applied: check it here
            terminated = bool(c.violated or abs(st[0]) >= c.limit or c.status != "ok")
            truncated = not terminated and (c.done or c.k >= c.n_periods)
            if terminated or truncated:
                break
        obs = self._observe(obs)
        if self.reward_fn is not None:
            reward = float(self.reward_fn(self, obs, force, c.true_state))
        elif terminated:
            reward -= self._cost_max() * max(c.n_periods - c.k, 0)
        self._episode_over = terminated or truncated
        return obs, float(reward), terminated, truncated, self._info()


class GuardWrapper(gymnasium.Wrapper):
    """The rail guard as a shield in front of any agent (safe RL).

    Wraps a :class:`CraneEnv` (built, or an id/kwargs for ``gymnasium.make``): the
    scenario's ``[guard]`` is switched on, so every command the agent gives passes the same
    compiled guard as a guarded simulation, before the drive.  ``info`` gains
    ``guard_interventions`` (this episode's total) and ``guard_intervened`` (whether it
    changed a command during this step).
    """

    def __init__(self, env: gymnasium.Env) -> None:
        base = env.unwrapped
        if not isinstance(base, CraneEnv):
            raise InputError(f"GuardWrapper: wraps an antiswing CraneEnv, not "
                             f"{type(base).__name__}")
        if not base.base_scenario.guard.enabled:
            sc = base.base_scenario
            ov = {"guard.enabled": True}
            if sc.guard.force_limit is None and sc.drive.force_limit is None:
                ov["guard.force_limit"] = base.force_limit  # the agent's largest force
            base.base_scenario = sc.with_overrides(ov)
            base.crane = Crane(base.base_scenario)
        super().__init__(env)
        self._count = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._count = info["guard_interventions"]
        info["guard_intervened"] = False
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        n = info["guard_interventions"]
        info["guard_intervened"] = n > self._count
        self._count = n
        return obs, reward, terminated, truncated, info


#: Keys a vectorised environment cannot vary: its cranes share one clock and layout.
_VECTOR_FIXED = ("simulation.", "drive.delay", "sensors.delay", "disturbance")
#: and on the hoisting crane (the hoist drive's queue is in the work array)
_VECTOR_FIXED_HOIST = ("hoist.drive_delay",)


class VectorCraneEnv(VectorEnv):
    """Many cranes stepped in one compiled call (``run_sampled_steps``: the batch kernel
    over the loop's external mode, parallel over cranes).

    Crane i is :class:`CraneEnv` with the same arguments, reset with ``seed + i``
    (Gymnasium's convention for vector environments): its observations, rewards,
    terminations and truncations are bit-identical to that scalar environment's
    (``tests/test_gym.py``).  Autoreset is Gymnasium's default ``NEXT_STEP``: the step
    after a crane's episode ended resets it (its action is ignored, reward 0).

    ``vary`` may not touch ``simulation.*``, ``drive.delay``, ``sensors.delay`` or the
    disturbances (the cranes share the clock and the work-array layout), nor on the
    hoisting crane ``hoist.drive_delay``.  On a hoisting scenario the compiled call is
    ``run_crane_steps`` (the same loop with the hoist) and each observation has the
    encoder's rope length as its fifth value, as :class:`CraneEnv`'s.

    ``num_threads``: threads of the compiled call (default: one per 1024 cranes, at most
    numba's thread count).  A call takes ~2 us per crane, so a thread only pays with
    enough cranes; on a busy machine a thread waiting for a core makes every call wait
    (docs/PERFORMANCE.md: 33 ms a call instead of 0.5 ms with 2 threads on 2 loaded cores).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, scenario="exp1", overrides: dict | None = None,
                 vary=(), reward_weights: dict | None = None,
                 force_limit: float | None = None, action_repeat: int = 1,
                 guard: bool = False, normalize_action: bool = False,
                 num_threads: int | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not (
                1 <= num_envs <= 100_000):
            raise InputError(f"VectorCraneEnv: num_envs = {short_repr(num_envs)}: must be an "
                             "integer in [1, 100000]")
        proto = CraneEnv(scenario, overrides, vary, reward_weights, None, force_limit,
                         action_repeat, guard, normalize_action)
        fixed = _VECTOR_FIXED + (_VECTOR_FIXED_HOIST if proto.hoisting else ())
        for v in proto.vary:
            if v.key.startswith(fixed):
                raise InputError(f"VectorCraneEnv: vary {v.key}: cannot be varied across "
                                 f"the cranes of one call ({', '.join(fixed)})")
        self._proto = proto
        self.num_envs = num_envs
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(proto.observation_space, num_envs)
        self.action_space = batch_space(proto.action_space, num_envs)
        from .loop import external_work_size

        pr = proto.crane._packed
        self._pr0 = pr
        n = num_envs
        self._P = np.zeros((n, pr.p.shape[0]))
        self._CP = np.zeros((n, 1))
        self._Z = np.zeros((n, 1))
        self._S0 = np.zeros((n, 4))
        self._STOP = np.zeros(n)
        nk = max(1, pr.kick_period.shape[0])
        self._KP = np.full((n, nk), pr.n_periods + 1, dtype=np.int64)
        self._KR = np.zeros((n, nk))
        self._DG = np.zeros((n, pr.dg.shape[0]))
        self._RNG = np.zeros((n, 4), dtype=np.uint64)
        self._GP = np.zeros((n, pr.gp.shape[0]))
        self._ACC = np.zeros((n, N_METRICS))
        self._hoisting = proto.hoisting
        hk = proto.crane._hoist
        self._hk0 = hk
        if hk is None:
            self._EW = np.zeros((n, external_work_size(pr.T, pr.dg)))
        else:  # the hoist's arrays, row i crane i's (the loop's arguments of run_crane)
            from .guard import N_GUARD

            self._PH = np.zeros((n, hk.ph.shape[0]))
            self._HC = np.zeros((n, hk.hc.shape[0]))
            self._HP = np.zeros((n, hk.hp.shape[0]))
            self._S0 = np.zeros((n, 6))
            self._SUB = np.zeros(n, dtype=np.int64)
            self._DGH = np.zeros((n, hk.dgh.shape[0]))
            self._GP = np.zeros((n, N_GUARD))  # (a guard that is off: zeros, flag 0)
            self._EW = np.zeros((n, external_work_size(pr.T, pr.dg, hk.dgh)))
        self._ACTIVE = np.zeros(n, dtype=np.bool_)
        self._STATUS = np.zeros((n, 3), dtype=np.int64)
        self._chi = np.zeros(n)
        self._xf = np.zeros(n)
        self._cmax = np.zeros(n)
        self._rngs: list = [None] * n
        self._needs_reset = np.ones(n, dtype=np.bool_)
        from .stepping import ExternalLaw

        loops = ExternalLaw.loops()
        self._kernel = loops.run_sampled_steps if hk is None else loops.run_crane_steps
        import numba

        most = numba.get_num_threads()
        if num_threads is None:
            num_threads = max(1, min(most, n // 1024))
        if isinstance(num_threads, bool) or not isinstance(num_threads, int) or not (
                1 <= num_threads <= most):
            raise InputError(f"VectorCraneEnv: num_threads = {short_repr(num_threads)}: must "
                             f"be an integer in [1, {most}]")
        self.num_threads = num_threads

    def _start(self, i: int) -> None:
        """Draw crane i's episode (scenario values, then its noise seed: the scalar
        environment's order) and zero its loop state."""
        from .metrics import metrics_init
        from .params import P_l
        from .rng import rng_state
        from .stepping import packed_external, packed_external_hoist

        rng = self._rngs[i]
        proto = self._proto
        hk = self._hk0
        if proto.vary:
            sc = proto._draw_scenario(rng)
            if self._hoisting:
                hk = packed_external_hoist(sc)
                pr = hk.pr
            else:
                pr = packed_external(sc.plant, sc.friction, sc.rail, sc.initial,
                                     sc.simulation, sc.disturbance, sc.drive, sc.sensors,
                                     sc.timing, sc.packed_guard())
        else:
            pr = self._pr0
        run_seed = int(rng.integers(0, 2**63 - 1))
        self._P[i] = pr.p
        if hk is None:
            self._S0[i] = pr.s0
            self._GP[i] = pr.gp
        else:
            self._S0[i] = hk.s0
            self._PH[i] = hk.ph
            self._HC[i] = hk.hc
            self._HP[i] = hk.hp
            self._SUB[i] = hk.substeps
            self._DGH[i] = hk.dgh
            self._GP[i] = 0.0 if hk.gp is None else hk.gp
        self._STOP[i] = pr.stop
        nk = pr.kick_period.shape[0]
        self._KP[i, :nk] = pr.kick_period
        self._KR[i, :nk] = pr.kick_rate
        self._DG[i] = pr.dg
        self._RNG[i] = rng_state(run_seed)
        self._chi[i] = pr.chi
        self._xf[i] = pr.x_f
        self._cmax[i] = proto._cost_max(pr)
        self._EW[i] = 0.0
        self._Z[i] = 0.0
        self._CP[i] = 0.0
        metrics_init(self._ACC[i], pr.chi, pr.x_f, pr.p[P_l], pr.release, pr.quiet,
                     pr.sway_band)

    def _run(self) -> None:
        import numba

        pr = self._pr0
        threads = numba.get_num_threads()
        numba.set_num_threads(self.num_threads)
        try:
            if self._hoisting:
                self._kernel(self._P, self._PH, self._HC, self._HP, self._CP, self._Z,
                             self._S0, pr.T, self._SUB, pr.n_periods, self._STOP,
                             pr.max_swing, self._KP, self._KR, self._DG, self._DGH,
                             self._RNG, self._GP, self._ACC, self._EW, self._ACTIVE,
                             self._STATUS)
            else:
                self._kernel(self._P, self._CP, self._Z, self._S0, pr.T, pr.substeps,
                             pr.n_periods, self._STOP, pr.max_swing, self._KP, self._KR,
                             self._DG, self._RNG, self._GP, self._ACC, self._EW,
                             self._ACTIVE, self._STATUS)
        finally:
            numba.set_num_threads(threads)

    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every crane: ``seed`` an int (crane i gets ``seed + i``), a list of
        seeds (None entries keep their generator) or None."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int) and not isinstance(seed, bool):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise InputError(f"VectorCraneEnv.reset: {len(seeds)} seeds for {n} cranes")
        for i in range(n):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            self._start(i)
        self._ACTIVE[:] = True
        self._run()
        self._needs_reset[:] = False
        return self._observations(), self._infos()

    def _observations(self) -> np.ndarray:
        """Each crane's observation (as :class:`CraneEnv`'s: on the hoisting crane with
        the encoder's rope length)."""
        if self._hoisting:
            return np.concatenate([self._EW[:, EW_XM:EW_XM + 4], self._EW[:, EW_LM:EW_LM + 1]],
                                  axis=1)
        return self._EW[:, EW_XM:EW_XM + 4].copy()

    def _infos(self) -> dict:
        g = self._ACC[:, M_G_INTERVENTIONS]
        return {"time": self._EW[:, EW_S_K].copy(),
                "guard_interventions": np.where(np.isfinite(g), g, 0.0).astype(np.int64)}

    def step(self, actions):
        """Step every crane with its action (see :meth:`CraneEnv.step`)."""
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64).reshape(n, -1)
        if a.shape[1] != 1 or not np.all(np.isfinite(a)):
            raise InputError(f"VectorCraneEnv.step: actions of shape {np.shape(actions)}: "
                             f"must be {n} finite forces")
        proto = self._proto
        f_max = proto.force_limit
        force = a[:, 0] * f_max if proto.normalize_action else a[:, 0].copy()
        force = np.minimum(f_max, np.maximum(-f_max, force))
        resetting = self._needs_reset.copy()
        for i in np.flatnonzero(resetting):
            self._start(i)
        live = ~resetting
        self._CP[live, 0] = force[live]
        self._ACTIVE[:] = True
        w = proto.reward_weights
        reward = np.zeros(n)
        term = np.zeros(n, dtype=np.bool_)
        trunc = np.zeros(n, dtype=np.bool_)
        n_periods = self._pr0.n_periods
        EW = self._EW
        for r in range(proto.action_repeat):
            self._run()
            if r == 0:
                self._ACTIVE[resetting] = False  # reset: they wait at their first instant
            m = self._ACTIVE
            x = EW[:, EW_X]
            th = EW[:, EW_X + 2]
            e = x - self._xf
            step_r = -(w["position"] * (e * e) + w["swing"] * (th * th)
                       + w["force"] * (force * force))
            reward[m] += step_r[m]
            t_now = (self._ACC[:, M_VIOLATED] != 0.0) | (np.abs(x) >= self._chi) | (
                EW[:, EW_STATUS] != 0.0)
            k = EW[:, EW_K]
            tr_now = ~t_now & ((EW[:, EW_PHASE] == 2.0) | (k >= n_periods))
            term |= m & t_now
            trunc |= m & tr_now
            self._ACTIVE &= ~(t_now | tr_now)
            if not self._ACTIVE.any():
                break
        left = np.maximum(n_periods - EW[:, EW_K], 0.0)
        reward[term] -= self._cmax[term] * left[term]
        self._needs_reset = term | trunc
        return (self._observations(), reward, term, trunc, self._infos())


def make_env(**kwargs) -> CraneEnv:
    """``gymnasium.make("antiswing/Crane-v0", **kwargs)``'s entry point."""
    return CraneEnv(**kwargs)


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="antiswing.gym:CraneEnv")


_register()
