"""The Gymnasium environment ``antiswing/Crane-v0`` (registered on ``import antiswing.gym``).

The environment is the stepping API (:class:`antiswing.stepping.Crane`), that is, the
compiled sampled loop every simulation runs, with its sensors, drive, timing, disturbances
and (optionally) the rail guard:

* **observation**: what the sensors give at the sampling instant, ``(x [m], xdot [m/s],
  theta [rad], thetadot [rad/s])`` as measured (float64; the true state with the
  scenario's sensors ideal);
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

``info`` holds ``time`` [s], ``true_state``, ``status``, ``guard_interventions`` and, at
the end of an episode, the run's ``metrics``.

:class:`GuardWrapper` puts the rail guard (docs/GUARD.md) between any agent and the crane:
it switches on the scenario's ``[guard]`` (the same compiled guard as every guarded run)
and reports in ``info`` how often it changed the agent's command.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces

from .errors import InputError, short_repr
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
        self.observation_space = spaces.Box(
            low=np.array([-x_hi, -big, -big, -big]), high=np.array([x_hi, big, big, big]),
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
    def _draw_scenario(self):
        if not self.vary:
            return self.base_scenario
        ov = {}
        for v in self.vary:
            if v.integer:
                ov[v.key] = int(self.np_random.integers(int(v.low), int(v.high) + 1))
            else:
                ov[v.key] = float(self.np_random.uniform(v.low, v.high))
        return self.base_scenario.with_overrides(ov)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: returns ``(observation, info)``."""
        super().reset(seed=seed)
        sc = self._draw_scenario()
        if sc is not self.crane.scenario:
            self.crane = Crane(sc)
        run_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs = self.crane.reset(seed=run_seed)
        self._episode_over = False
        return obs, self._info()

    def _info(self) -> dict:
        c = self.crane
        info = {"time": c.time, "true_state": c.true_state, "status": c.status,
                "guard_interventions": c.guard_interventions}
        if self._episode_over:
            info["metrics"] = c.metrics
        return info

    def _cost_max(self) -> float:
        w = self.reward_weights
        c = self.crane
        sc = c.scenario
        return (w["position"] * (c.limit + abs(c.target)) ** 2
                + w["swing"] * math.radians(sc.simulation.max_swing_deg) ** 2
                + w["force"] * self.force_limit ** 2)

    def reward(self, true_state: np.ndarray, force: float) -> float:
        """The default reward at ``true_state`` for the command ``force`` [N] (no
        termination penalty): ``-(w_position (x - x_f)^2 + w_swing theta^2 + w_force
        F^2)``."""
        w = self.reward_weights
        e = float(true_state[0]) - self.crane.target
        return -(w["position"] * e * e + w["swing"] * float(true_state[2]) ** 2
                 + w["force"] * float(force) ** 2)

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


def make_env(**kwargs) -> CraneEnv:
    """``gymnasium.make("antiswing/Crane-v0", **kwargs)``'s entry point."""
    return CraneEnv(**kwargs)


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="antiswing.gym:CraneEnv")


_register()
