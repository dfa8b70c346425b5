"""Agent-side observation and action transforms, applied identically in training and evaluation
(the training ``VecEnv`` wrapper :class:`~flexsat_gym.agents.sb3_vec_env.AgentIOVecEnv` and
:class:`~flexsat_gym.agents.policies.TrainedPolicy` share :class:`AgentIO`).

* ``action_scale`` s: the policy's action a in [-1, 1] commands s·a (a finer action resolution
  around zero torque; a policy with a small output bias then drifts less).
* ``residual`` (a baseline name, e.g. ``lqg``): residual policy learning — the env receives
  clip(base(obs) + s·a, -1, 1), base the classical controller on the same raw observation; the
  policy learns a correction.  (A residual policy is reported as such, never as plain RL.)
* ``time_feature``: the observation gets one more entry, 1 − t/T (t the steps since the
  episode started, T the env's step limit), as sb3-contrib's ``TimeFeatureWrapper`` (what
  rl-baselines3-zoo adds on time-limited tasks): the policy can tell the start of an episode
  from its end.
  ``time_feature: N`` (an integer): the same with T = N steps (clipped at 0 after N steps).
* ``observe_base`` (with ``residual``): the observation also holds the base controller's
  command for this step (3 entries, in action units [-1, 1]) — what the residual corrects.
* ``observe_estimate`` (with ``residual: lqg``): the observation also holds what the LQG knows
  after its command — its Kalman estimate of the state, its copy of the actuator (lag state and
  delay buffer) and how far the torque bound and the rate limit clipped its linear command —
  each group scaled to O(1) (:meth:`~flexsat_gym.control.baselines.LQGController.estimate_features`).
  Computed from the env's sensors only: not privileged.
* ``observe_sensors: false`` (with ``observe_estimate``): the policy observes the estimate (and
  the other additions) only, not the env's raw sensor channels — the LQG's estimate already
  holds what the sensors say, filtered; a linear policy on raw rates would also feel the gyro
  bias, which the estimate removes.
* ``residual_steps`` N (with ``residual``): the correction acts in the first N steps of each
  episode only; afterwards the env gets the base command alone (a learned start-up correction
  of a classical controller).
* ``action_increments`` (not with ``residual``): the policy commands the torque's rate, not the
  torque: the agent holds a command u (3 entries, action units, 0 at every episode start) and
  per step sets u <- clip(u + s·a·r·dt / T_max, -1, 1) and sends u to the env (a in [-1, 1],
  s the ``action_scale``, dt [s] the env's step, T_max [N m] its torque bound per axis, r
  [N m/s] the env's actuator rate limit for ``true`` or the number given); the observation
  also holds u.  Exploration noise on a then moves the command as a random walk of steps no
  larger than the rate limit allows, instead of jumping by the whole torque range each step;
  a bias of the policy's mean integrates as well (b per step ramps u by b·r·dt/T_max per
  step), so the policy has to learn feedback on u to hold the torque.

Order of the policy's observation: [raw env observation], [time feature], [base command],
[integrated command], [base estimate];
then (outside this module) VecNormalize, then frame stacking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from flexsat_gym.control import make_baseline


def extra_dims(io: dict, n_estimate: int = 0) -> int:
    """Entries the ``time_feature``, ``observe_base``, ``action_increments`` and
    ``observe_estimate`` settings add to the observation (``n_estimate``: the base controller's
    number of estimate features)."""
    return (int(bool(io.get("time_feature"))) + (3 if io.get("observe_base") else 0)
            + (3 if io.get("action_increments") else 0)
            + (int(n_estimate) if io.get("observe_estimate") else 0))


def increment_bound(env, rate: bool | float = True) -> np.ndarray:
    """The largest change of the torque command per step (3,) in action units,
    ``r·dt / T_max`` (``r`` [N m/s]: the actuator's rate limit of ``env`` (single or vector
    FlexSat env) for ``True``, else ``rate``; ``dt`` [s] the env's step, ``T_max`` [N m] its
    torque bound per axis).  ValueError when ``rate`` is ``True`` and the env has no rate limit."""
    cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    if cfg is None:
        raise ValueError("action_increments: needs the FlexSat env (its step, torque bound and "
                         "rate limit)")
    if rate is True:
        rate = cfg.actuator.rate_limit
        if rate is None:
            raise ValueError("action_increments: true needs an env with an actuator rate limit; "
                             "give the rate in N m/s instead (action_increments: 0.5)")
    return (float(rate) * float(cfg.dt) / np.asarray(cfg.actuator.max_torque, dtype=float)).astype(np.float32)


def estimate_size(io: dict, env) -> int:
    """Number of estimate features ``observe_estimate`` adds for ``env`` (0 without it)."""
    if not io.get("observe_estimate"):
        return 0
    base = make_baseline(io.get("residual") or "lqg", env)
    return int(sum(base.feature_sizes().values()))


def augmented_space(space: spaces.Box, extra: int, n_stack: int = 1, n_estimate: int = 0,
                    sensors: bool = True) -> spaces.Box:
    """``space`` (dropped if not ``sensors``) with ``extra`` entries appended — in [-1, 1], the
    last ``n_estimate`` of them (estimate features) unbounded — stacked ``n_stack`` times."""
    if not extra and n_stack == 1 and sensors:
        return space
    small = extra - n_estimate
    keep_lo, keep_hi = (space.low, space.high) if sensors else (space.low[:0], space.high[:0])
    lo = np.concatenate([keep_lo, np.full(small, -1.0, space.dtype), np.full(n_estimate, -np.inf, space.dtype)])
    hi = np.concatenate([keep_hi, np.full(small, 1.0, space.dtype), np.full(n_estimate, np.inf, space.dtype)])
    return spaces.Box(np.tile(lo, n_stack), np.tile(hi, n_stack), dtype=space.dtype)


@dataclass(frozen=True)
class AgentIOSpec:
    """The agent-side transforms of a run (see the module doc): ``scale`` (``action_scale``),
    ``residual`` (the base controller's name), ``time_feature`` (true, or a horizon in steps),
    ``observe_base``, ``residual_steps``, ``observe_estimate``, ``observe_sensors``,
    ``action_increments`` (true: the env's rate limit, or a rate in N m/s); combinations that
    cannot work are a ValueError."""

    scale: float = 1.0
    residual: str | None = None
    time_feature: bool | int = False
    observe_base: bool = False
    residual_steps: int | None = None
    observe_estimate: bool = False
    observe_sensors: bool = True
    action_increments: bool | float = False

    def __post_init__(self) -> None:
        residual = self.residual or None
        inc = self.action_increments
        if not isinstance(inc, bool) and (not isinstance(inc, (int, float)) or not np.isfinite(inc)
                                          or inc <= 0):
            raise ValueError(f"action_increments: expected true/false or a rate limit in N m/s > 0, "
                             f"found {inc!r}")
        if inc is not False and residual:
            raise ValueError(f"action_increments: not with a residual base controller (the policy "
                             f"would integrate a correction), found residual: {residual!r}")
        if self.observe_base and not residual:
            raise ValueError("observe_base: needs a residual base controller (residual: NAME)")
        if self.observe_estimate and residual != "lqg":
            raise ValueError(f"observe_estimate: needs residual: lqg (the estimate is the LQG's), "
                             f"found residual: {residual!r}")
        if not self.observe_sensors and not self.observe_estimate:
            raise ValueError("observe_sensors: false needs observe_estimate: true (the policy "
                             "would observe no state)")
        steps = self.residual_steps
        if steps is not None and (not residual or isinstance(steps, bool) or not isinstance(steps, int)
                                  or steps < 1):
            raise ValueError(f"residual_steps: expected an integer >= 1 with a residual base "
                             f"controller, found {steps!r}")
        tf = self.time_feature
        if not isinstance(tf, bool) and (not isinstance(tf, int) or tf < 1):
            raise ValueError(f"time_feature: expected true/false or a horizon in steps >= 1, "
                             f"found {tf!r}")

    @classmethod
    def from_hyperparams(cls, hp: dict) -> AgentIOSpec:
        """The transforms of a run's hyperparameters (``action_scale``, ``residual``,
        ``time_feature``, ``observe_base``, ``observe_estimate``, ``observe_sensors``,
        ``residual_steps``, ``action_increments``)."""
        return cls(float(hp.get("action_scale", 1.0)), hp.get("residual") or None,
                   time_feature=hp.get("time_feature") or False,
                   observe_base=bool(hp.get("observe_base", False)),
                   residual_steps=hp.get("residual_steps"),
                   observe_estimate=bool(hp.get("observe_estimate", False)),
                   observe_sensors=bool(hp.get("observe_sensors", True)),
                   action_increments=hp.get("action_increments") or False)


class AgentIO:
    """Batched observation augmentation and action transform with their per-env state (the
    base controller's memory and the step counters), for the transforms ``spec`` on ``env``
    (``max_steps``: the env's step limit, for the time feature).

    Per step: ``obs = io.observe(raw, episode_start)`` (augmented observation for the
    policy), then ``env_action = io.act(policy_action)``.  With ``action_increments``,
    ``command`` (B, 3) is the integrated command the env received last (0 after a start)."""

    def __init__(self, spec: AgentIOSpec, env=None, max_steps: int | None = None) -> None:
        self.spec = spec
        self.scale, self.residual = float(spec.scale), spec.residual or None
        self.observe_sensors = bool(spec.observe_sensors)
        self.time_feature, self.observe_base = bool(spec.time_feature), bool(spec.observe_base)
        self.observe_estimate = bool(spec.observe_estimate)
        self.residual_steps = spec.residual_steps
        if not isinstance(spec.time_feature, bool):
            max_steps = spec.time_feature
        if self.time_feature and not (max_steps and max_steps > 0):
            raise ValueError("time_feature: needs the env's step limit (max_episode_steps)")
        self.max_steps = int(max_steps) if max_steps else None
        self.base = None
        self.state = None           # the base controller's state
        self.steps = None           # (B,) steps since the episode started
        self._cmd = None            # (B, 3) the base command for the current observation
        self.command = None         # (B, 3) the integrated command (action_increments)
        self.increment = None       # (3,) its largest change per step [action units]
        if spec.action_increments is not False:
            self.increment = increment_bound(env, spec.action_increments)
        if self.residual:
            self.base = make_baseline(self.residual, env)
        self.n_estimate = int(sum(self.base.feature_sizes().values())) if self.observe_estimate else 0

    @property
    def identity(self) -> bool:
        return (self.base is None and self.scale == 1.0 and not self.time_feature and self.observe_sensors
                and self.increment is None)

    @property
    def extra_dims(self) -> int:
        """Entries added to the observation."""
        return extra_dims({"time_feature": self.time_feature, "observe_base": self.observe_base,
                           "observe_estimate": self.observe_estimate,
                           "action_increments": self.increment is not None}, self.n_estimate)

    def observation_space(self, space: spaces.Box) -> spaces.Box:
        return augmented_space(space, self.extra_dims, n_estimate=self.n_estimate,
                               sensors=self.observe_sensors)

    @property
    def changes_observation(self) -> bool:
        return bool(self.extra_dims) or not self.observe_sensors

    def _features(self, raw, steps, cmd, state=None):
        parts = [np.asarray(raw, dtype=np.float32)] if self.observe_sensors else []
        if self.time_feature:
            parts.append((1.0 - np.minimum(steps, self.max_steps) / self.max_steps)[:, None])
        if self.observe_base:
            parts.append(cmd)
        if self.increment is not None:
            parts.append(self.command)
        if self.observe_estimate:
            parts.append(self.base.estimate_features(state))
        return np.concatenate(parts, axis=1).astype(np.float32)

    def observe(self, raw: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """The policy's observation (B, n + extra) for raw observations (B, n); advances the
        base controller and the step counters (``episode_start`` (B,) resets them)."""
        raw = np.asarray(raw)
        start = np.asarray(episode_start, dtype=bool).reshape(-1)
        B = raw.shape[0]
        if self.steps is None or self.steps.shape[0] != B:
            self.steps = np.zeros(B, dtype=np.int64)
            self.command = np.zeros((B, 3), dtype=np.float32)
            start = np.ones(B, dtype=bool)
        else:
            self.steps = self.steps + 1
        self.steps[start] = 0
        self.command[start] = 0.0
        if self.base is not None:
            self._cmd, self.state = self.base.predict(raw, state=self.state, episode_start=start,
                                                      deterministic=True)
            self._cmd = np.asarray(self._cmd, dtype=np.float32).reshape(B, -1)
        return raw.astype(np.float32) if not self.changes_observation else \
            self._features(raw, self.steps, self._cmd, self.state)

    def peek(self, raw: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """The observation for ``raw`` at ``steps`` without advancing any state (for SB3's
        ``terminal_observation``: the value of a truncated episode's last state)."""
        raw = np.asarray(raw)
        if not self.changes_observation:
            return raw.astype(np.float32)
        cmd = st = None
        if self.observe_base or self.observe_estimate:
            cmd, st = self.base.predict(raw, state=self.state, episode_start=np.zeros(len(raw), bool),
                                        deterministic=True)
            cmd = np.asarray(cmd, dtype=np.float32).reshape(len(raw), -1)
        return self._features(raw, np.asarray(steps), cmd, st)

    def act(self, a: np.ndarray) -> np.ndarray:
        """The env's action for the policy's action ``a`` (B, 3) at the last observation (with
        ``action_increments``: advances the integrated command, which is the env's action)."""
        a = np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0) * self.scale
        if self.increment is not None:
            self.command = np.clip(self.command + a * self.increment, -1.0, 1.0).astype(np.float32)
            return self.command.copy()
        if self.residual_steps is not None:
            a = np.where((self.steps < self.residual_steps)[:, None], a, 0.0)
        if self.base is not None:
            a = a + self._cmd
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def agent_io_from_hyperparams(hp: dict, env, max_steps: int | None) -> AgentIO:
    """The :class:`AgentIO` of a run's hyperparameters (:meth:`AgentIOSpec.from_hyperparams`)."""
    return AgentIO(AgentIOSpec.from_hyperparams(hp), env, max_steps)


class FrameStacker:
    """The last ``n`` observations, concatenated oldest first, batched, with SB3's
    ``VecFrameStack`` semantics (what the ``frame_stack`` hyperparameter trains with): at an
    episode start the history is zero and the newest slot holds the first observation."""

    def __init__(self, n: int) -> None:
        if int(n) < 1:
            raise ValueError(f"frame_stack: expected an integer >= 1, found {n!r}")
        self.n = int(n)
        self.stack = None

    def __call__(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        B, d = obs.shape
        start = np.asarray(episode_start, dtype=bool).reshape(-1)
        if self.stack is None or self.stack.shape != (B, self.n * d):
            self.stack = np.zeros((B, self.n * d), dtype=np.float32)
            start = np.ones(B, dtype=bool)
        self.stack = np.roll(self.stack, -d, axis=1)
        self.stack[start] = 0.0
        self.stack[:, -d:] = obs
        return self.stack.copy()
