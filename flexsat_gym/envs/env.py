"""The single FlexSat environment (a batch of one of :class:`FlexSatCore`)."""

from __future__ import annotations

import copy
from dataclasses import fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .config import EnvConfig, load_config
from .core import DesignAPI, FlexSatCore
from .info_format import check_info_format, flat_info
from .render import FrameRenderer
from .render_plugins import load_plugin, plugin_modes

__all__ = ["FlexSatEnv", "Info", "unbatch_info", "check_keywords", "render_modes"]

#: the keyword arguments the envs take besides their own: the sections of :class:`EnvConfig`
CONFIG_KEYWORDS = tuple(f.name for f in fields(EnvConfig))


def check_keywords(owner: str, kwargs: dict) -> None:
    """Python's ``TypeError`` for a keyword that is no config section (what a caller probing
    for an optional argument, such as TorchRL's ``frameskip``, expects); bad values inside a
    known section stay :class:`ConfigError`."""
    for k in kwargs:
        if k not in CONFIG_KEYWORDS:
            raise TypeError(f"{owner}.__init__() got an unexpected keyword argument {k!r} "
                            f"(expected config, render_mode, info_format or one of "
                            f"{', '.join(CONFIG_KEYWORDS)})")


def render_modes() -> list[str]:
    """The render modes this installation supports: ``"rgb_array"``, and the plugin modes that
    can work here (:mod:`flexsat_gym.envs.render_plugins`): ``"rerun"`` where rerun-sdk (the
    ``viz`` extra) is installed."""
    return ["rgb_array"] + plugin_modes()


class FlexSatEnv(DesignAPI, gym.Env):
    r"""
    ## Description

    A rigid hub carrying flexible appendages (Euler–Bernoulli beams bending in two directions,
    with geometric stiffening) floats free in space, simulated with the hybrid equations of
    motion in body-axis quasi-coordinates of L. Meirovitch (:mod:`flexsat_gym.dynamics`). The
    agent applies a body-axis torque to the hub (reaction wheels) and observes gyro rates, a star
    tracker and strain gauges on the appendages.  The tasks that share this class:

    * ``FlexSat-Vibration-v0`` — the appendages start excited (random modal amplitudes and
      velocities, as after a thruster firing or a docking), the hub at the target attitude: damp
      the vibration and hold pointing.
    * ``FlexSat-Slew-v0`` — rest-to-rest reorientation to a random target attitude (angle in
      ``task.angle_range_deg``, about ``task.axis``), arriving with small residual vibration.
    * ``FlexSat-Disturbance-v0`` — hold the attitude against a random bias torque, white torque
      noise and random impulses.
    * ``FlexSat-WheelSlew-v0`` — a large slew (30–45° about body z) with reaction wheels whose
      momentum limit binds (``actuator.kind: reaction_wheels``, preset ``wheel_slew``): the
      default four-wheel pyramid (0.05 kg m², 0.25 N m, 6000 rpm = 628.3 rad/s, friction) starts
      with a null-space bias momentum (±565.5 rad/s, 90 % of the limit, no net body momentum).
      The yaw inertia is 1264 kg m² and the wheels' body torque about z at most
      4 × 0.25 / √3 = 0.577 N m, so the minimum-time bang-bang slew takes T = 2 √(Iθ/τ) =
      68–83 s with a peak momentum τT/2 = 19.5–23.9 N m s, i.e. 8.5–10.4 N m s (169–207 rad/s)
      on every wheel, while two of them have 3.1 N m s (62.8 rad/s) left before their limit: a
      naive bang-bang (all four wheels at full torque) stops those two after 12.6 s.  Managing
      the null-space momentum (or any other use of the wheels' redundancy) is part of the task.
    * ``FlexSat-ThrusterVibration-v0`` — the Vibration task with ten times the initial elastic
      energy (0.05–0.5 J), flown with 16 on/off thrusters (``actuator.kind: thrusters``, preset
      ``thruster_vibration``): a thruster commanded on fires its 20 ms minimum impulse bit, and
      the propellant counts in the reward.  On/off firing is not convex (the oracle plans its
      convex hull: duty cycles with on-times up to the pulse), and the wing-tip thrusters can
      push the structure where its modes move most.
    * ``FlexSat-ThrusterSlew-v0`` — the Slew task (2–10° about body z, arrive quiet) flown with
      the same 16 on/off thrusters and 20 ms pulses (preset ``thruster_slew``), propellant in the
      reward: a slew must be started and stopped by pulses, and every pulse rings the wings.

    The default spacecraft is a 400 kg hub (inertia 200 kg m², radius 1 m) with two 10 m
    Kane–Ryan–Banerjee beams as wings along ±x (yaw inertia ≈ 1264 kg m², first free-free modes
    0.6 Hz and 1.3 Hz, 16 elastic coordinates); presets ``kane`` and ``two_arrays_antenna`` and
    any YAML file can replace it.  Control step ``dt`` = 0.05 s (20 Hz), fourth-order
    exponential integrator.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: the commanded torque as a fraction of ``actuator.max_torque``
    (default 1 N m per axis).  Values outside [-1, 1] are clipped; a NaN/inf entry or a wrong
    shape raises ``ValueError``.  Optional actuator stages, in this order: delay
    (``delay_steps``), first-order lag (``lag_time_constant`` [s]), rate limit
    (``rate_limit`` [N m/s]), saturation (``saturation`` [N m]).

    | Num | Action                   | Min | Max | Unit (after scaling)      |
    |-----|--------------------------|-----|-----|---------------------------|
    | 0   | torque about body x      | -1  | 1   | N m (× max_torque[0])     |
    | 1   | torque about body y      | -1  | 1   | N m (× max_torque[1])     |
    | 2   | torque about body z      | -1  | 1   | N m (× max_torque[2])     |

    With ``actuator={"kind": "reaction_wheels"}`` the action is ``Box(-1, 1, (4,), float32)``:
    the motor torque commands of the four pyramid wheels (rw1..rw4, spin axes at azimuths
    45°, 135°, 225°, 315°, 54.7° from body z), as fractions of the wheels' torque limit
    (0.25 N m); the same delay, lag and rate limit act on each wheel's command
    (``max_torque`` and ``saturation`` stay at their defaults: the wheel limit scales and
    saturates).  A wheel at its speed limit takes no command that would speed it up further
    (Eq. W2 of the dynamics).

    With ``actuator={"kind": "thrusters"}`` the spacecraft carries the dynamics' reaction-control
    set (:func:`flexsat_gym.dynamics.rcs_thrusters`: 12 hub thrusters of 0.5 N in pure couples,
    two 0.1 N thrusters at each wing tip along ±z; 20 ms minimum impulse bit).  With
    ``actuator.command: on_off`` (default) the action is ``MultiBinary(16)``: a 1 fires that
    thruster for ``actuator.pulse_time`` from the start of the step (the whole step when unset),
    integrated as fired; with ``duty_cycle`` it is ``Box(0, 1, (16,), float32)``, the on-time as a
    fraction of the step (rounded to ``pulse_resolution``; under the minimum impulse bit: not
    fired, counted in ``info["thruster_dropped"]``).  The delay applies; lag and rate limit are
    refused.

    ## Observation Space

    ``Box(float32)``, the configured channels concatenated, each ``value / scale`` and clipped
    to ±``sensors.obs_clip`` (100).  Default (all three tasks, default spacecraft, gauges at the
    root and mid-span of each wing): 17 elements.  ``env.observation_layout()`` returns the
    slices, units, scales and noise levels of the actual configuration.

    | Slice  | Channel            | Unit  | Scale   | Noise (default std)                     |
    |--------|--------------------|-------|---------|-----------------------------------------|
    | 0:3    | gyro               | rad/s | 0.02    | 2e-5 white + bias N(0, 2e-5), walk 1e-6/√s |
    | 3:6    | attitude (error)   | rad   | 0.1     | 5e-5 (star tracker, ≈10 arcsec)         |
    | 6:14   | strain gauges      | m/m   | 1e-5    | 2e-8 (0.02 microstrain)                 |
    | 14:17  | previous action    | -     | 1       | none                                    |

    Strain gauge order: appendage, station (fraction of length), bending direction (e2, e3).
    With ``sensors={"include_true_state": True}`` the true state in the ``model.linearize``
    layout ``[R (m), e (rad), V (m/s), omega (rad/s), eta (m), eta_dot (m/s)]`` (12 + 2N values,
    unscaled) is appended (for full-state control); it is never observed otherwise, but is
    always in ``info["state"]``.  ``sensors={"noise": False}`` switches all noise off.
    With reaction wheels the previous action has one entry per wheel and a ``wheel_speed``
    channel follows it: tachometer speeds of the rotors relative to the hub [rad/s], scale
    ``sensors.wheel_speed_scale`` (628.3), white noise ``sensors.wheel_speed_noise_std``
    (0.1 rad/s).

    ## Rewards

    ``reward = pointing + vibration + effort + action_rate + settle + termination``, each term in
    ``info["reward_terms"]`` (defaults in brackets):

    * ``pointing = -w_p |e| / e_ref`` [w_p = 0.1, e_ref = 1 deg]; e = rotvec(q_target* ⊗ q);
    * ``vibration = -w_v E_el / E_ref`` [w_v = 0.1, E_ref = 0.01 J], E_el = ½ η̇ᵀM η̇ + ½ ηᵀK η
      (``reward.vibration: strain`` uses the mean squared gauge strain / (1e-5)² instead);
    * ``effort = -w_u mean((τ / τ_max)²)`` [w_u = 0.01], τ the applied torque (with reaction
      wheels: the wheels' applied motor commands over their torque limit, mean over the wheels);
    * ``action_rate = -w_r mean((a - a_prev)²)`` [w_r = 0, off];
    * ``settle = +b`` while |e| < 0.1°, |ω| < 1e-3 rad/s and E_el < 1e-4 J [b = 0, off];
    * ``termination = -100`` on a terminating step.

    ## Starting State

    * ``FlexSat-Vibration-v0`` — the target is the identity; the elastic coordinates are a
      random combination of the states left by hub-torque bursts (every mode the torque can
      excite gets a random amplitude and phase; the symmetric modes it cannot reach start at
      rest), scaled to an elastic energy uniform in [0.005, 0.05] J (tip deflections of a few
      cm); hub velocity and rate make the total momentum zero.
    * ``FlexSat-Slew-v0`` — rest, undeformed, at the identity; target = rotation by U(2°, 10°)
      (random sign) about body z.
    * ``FlexSat-WheelSlew-v0`` — rest, undeformed, at the identity, wheels at
      (565.5, −565.5, 565.5, −565.5) rad/s relative to the hub; target = rotation by U(30°, 45°)
      (random sign) about body z.
    * ``FlexSat-Disturbance-v0`` — rest, undeformed, at the (identity) target; bias torque
      N(0, 0.05²) N m per axis, white torque noise N(0, 0.05²) N m, impulses of 0.05–0.3 N m s
      at 0.1 per second.

    The gyro bias is drawn at
    every reset.  ``reset(options=...)`` accepts ``"state"`` (an exact initial state, (nx,)),
    ``"target"`` (target quaternion, scalar first) and ``"physics"`` (exact physical
    parameters: ``bending_stiffness_scale``, ``mass_per_length_scale``, ``hub_inertia_scale``,
    ``damping_ratio``; the scales in [0.001, 1000], the ratio in [0, 1)); options hold for that
    reset only (the vector env applies them to all its envs, and its autoresets use none). A bad
    option raises ``ValueError`` naming it; a reset that raises leaves the env needing a reset
    (``step`` raises ``ResetNeeded``).

    ## Episode End

    * Termination: the true strain at any gauge station exceeds ``reward.max_strain``
      (200 microstrain; ``info["reason"] == "structural_limit"``), or the fixed-step
      integrator diverged (``"integrator_unstable"``: a non-finite state, a hub rate beyond
      0.4 rad per step (8 rad/s at dt 0.05 s), or a non-finite reward; the last trusted state
      is kept and the reward stays finite; ``info["fastest_rate"]`` is ``|omega|`` [rad/s]).
      ``info["reason_detail"]`` explains.  ``info["reason"]`` is ``""`` otherwise.
    * Truncation: by the ``TimeLimit`` wrapper, at the id's ``max_episode_steps``.
    * ``reward_threshold`` (default settings): about the mean return of a classical baseline
      (the full-state LQR; with reaction wheels the best one, see below), rounded towards
      easier.
    * ``FlexSat-Vibration-v0`` — 600 steps (30 s); ``reward_threshold`` -10 (LQR -6.2, zero
      torque -33).
    * ``FlexSat-Slew-v0`` — 1000 steps (50 s); ``reward_threshold`` -120 (LQR -98, zero torque
      -435).
    * ``FlexSat-Disturbance-v0`` — 600 steps (30 s); ``reward_threshold`` -5 (LQR -4.2, zero
      torque -107).
    * ``FlexSat-WheelSlew-v0`` — 2000 steps (100 s); ``reward_threshold`` -3500 (shaped
      slew with wheel allocation -3458, PD -3883, zero torque -7479).
    * ``FlexSat-ThrusterVibration-v0`` — 600 steps (30 s); ``reward_threshold`` -300 (lqg
      through allocation and PWPF modulation -253.1 on 4 episodes, zero thrust -344.8).
    * ``FlexSat-ThrusterSlew-v0`` — 1000 steps (50 s); ``reward_threshold`` -250 (lqg
      through allocation and PWPF modulation -243.3 on 20 episodes, shaped -245.1, zero thrust
      -466.0).

    ## Info

    ``state`` (true state, (nx,)), ``reward_terms``, ``reason``, ``attitude_error`` [rad],
    ``target_attitude`` (quaternion), ``torque`` (applied, [N m]), ``disturbance_torque``
    [N m], ``elastic_energy`` [J], ``strain`` (true gauge strains [m/m]), ``time`` [s],
    ``model_index``; after a step also ``fastest_rate`` (``|omega|`` of the stepped state
    [rad/s]); after reset also ``physics`` (the parameters of this episode's model).  With
    reaction wheels ``torque`` is the body torque of the applied wheel commands, ``-A^T tau_w``
    [N m] (friction and the gyroscopic term left out), and a step adds ``wheel_torque`` (the
    applied motor commands [N m]), ``wheel_speed`` (true rotor speeds relative to the hub
    [rad/s]), ``wheel_momentum`` (axial momenta [N m s]) and ``wheel_clipped`` (how many
    wheels the speed limit stops from taking their command).
    ``info_format="flat"`` gives the same content as numbers only, without nesting
    (``reward_<term>``, ``physics_<field>``, ``reason_code``; :mod:`flexsat_gym.envs.info_format`),
    the layout TorchRL's ``GymEnv(id, num_envs=N)`` can read.

    ## Arguments

    ``gym.make("FlexSat-Slew-v0", **kwargs)``:

    | Argument          | Default          | Meaning                                           |
    |-------------------|------------------|---------------------------------------------------|
    | ``config``        | None             | EnvConfig, mapping, preset name or YAML path      |
    | ``spacecraft``    | ``"default"``    | preset name, YAML path or mapping                 |
    | ``task``          | the id's task    | task name or mapping (``kind`` + task settings)   |
    | ``sensors``       | see above        | mapping of :class:`SensorConfig` fields           |
    | ``actuator``      | 1 N m, ideal     | mapping of :class:`ActuatorConfig` fields (``kind``) |
    | ``reward``        | see above        | mapping of :class:`RewardConfig` fields           |
    | ``randomization`` | off              | mapping of :class:`RandomizationConfig` fields    |
    | ``dt``            | 0.05             | control step [s]                                  |
    | ``geometric_stiffening`` | True      | axial-load stiffening of the beams                |
    | ``render_mode``   | None             | ``"rgb_array"`` or ``"rerun"`` (``viz`` extra)    |
    | ``info_format``   | ``"nested"``     | ``"flat"``: no nested dict or string in ``info``  |

    Any other keyword raises ``TypeError`` ("got an unexpected keyword argument"); a bad value
    inside a known section raises :class:`ConfigError` naming the field.
    ``metadata["render_modes"]`` of an instance lists ``"rerun"`` only where rerun-sdk is
    installed (so ``check_env`` passes without the ``viz`` extra).

    For designing classical controllers: ``env.unwrapped.model`` (the model of the current
    episode; ``nominal_model`` without randomisation), ``env.unwrapped.config``,
    ``env.unwrapped.state`` (true state), ``env.unwrapped.target_attitude``,
    ``env.unwrapped.observation_layout()``.

    ## Version History

    Gymnasium's rule: a change that alters results (dynamics, reward, observation, episode end)
    bumps the id's version; each entry says what changed (see ``CHANGELOG.md``).

    * v0: initial release (flexsat_gym 0.1.0).
    """

    #: "rerun" stays listed here so that gym.make passes render_mode="rerun" on (the env then
    #: raises the install hint without the viz extra); an instance lists the modes installed
    metadata = {"render_modes": ["rgb_array", "rerun"], "render_fps": 20}
    _members = 0

    def __init__(self, task: Any = "vibration", config: Any = None, render_mode: str | None = None,
                 rerun_path: str | None = None, rerun_spawn: bool = False,
                 info_format: str = "nested", **kwargs) -> None:
        check_keywords(type(self).__name__, kwargs)
        self.info_format = check_info_format(info_format)
        self.config: EnvConfig = load_config(config, task=task, **kwargs)
        self.core = FlexSatCore(self.config, 1)
        high = self.core.layout.high
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = self.core.action_space()
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.config.dt))}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or one of "
                             f"{self.metadata['render_modes']}, found {render_mode!r}")
        self.metadata["render_modes"] = render_modes()
        self.render_mode = render_mode
        self._frames = None        # rgb_array frame renderer, made at the first render()
        self._seed: int | None = None    # the last reset seed given (the recording's seed)
        self._has_reset = False   # step() before reset() raises, as gymnasium's OrderEnforcing
        self._plugin = None        # the render-mode plugin (render_mode="rerun": viz's recorder)
        if render_mode not in (None, "rgb_array"):   # fails now, with the install hint
            self._plugin = load_plugin(render_mode)(self, path=rerun_path, spawn=rerun_spawn)

    # --------------------------------------------------------------- controller-design API
    @property
    def model(self):
        """The :class:`HybridModel` of the current episode (differs from the nominal one only
        with domain randomisation or ``options["physics"]``)."""
        return self.core.model_of(0)

    # --------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # a reset that raises leaves the env needing a reset (step raises ResetNeeded): the core
        # may be half reset
        self._has_reset = False
        super().reset(seed=seed)
        if seed is not None:
            self._seed = seed
        obs, info = self.core.reset([0], [self.np_random], options)
        if self._plugin is not None:
            self._plugin.reset(obs[0], self._nested(info), self._seed)
        self._has_reset = True
        return obs[0], self._nested(info) if self.info_format == "nested" else self._flat(info)

    def step(self, action):
        if not self._has_reset:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        a = self.core.validate_action(action, (self.core.n_action,))
        obs, reward, terminated, info = self.core.step(a[None], [self.np_random])
        out = unbatch_info(info) if self.info_format == "nested" else self._flat(info)
        if self._plugin is not None:
            self._plugin.step(obs[0], out if self.info_format == "nested" else unbatch_info(info), a)
        return obs[0], float(reward[0]), bool(terminated[0]), False, out

    def _nested(self, reset_info: dict) -> dict:
        info = unbatch_info(reset_info)
        info["physics"] = self.core.params_of(0)
        return info

    def _flat(self, info: dict) -> dict:
        return unbatch_info(flat_info(info, self.core.params_batch([0])))

    def render(self):
        if self.render_mode == "rgb_array":      # the scene of the rerun view (envs/render.py)
            if self._frames is None:
                self._frames = FrameRenderer(strain_limit=self.config.reward.max_strain)
            return self._frames.render(self.model, self.core.x[0], self.core.q_target[0],
                                       t=float(self.core.steps[0]) * self.config.dt,
                                       max_torque=self.core.actuator.body_max_torque)
        return None

    def close(self) -> None:
        if self._plugin is not None:
            self._plugin.close()


class Info(dict):
    """The single env's ``info``: a plain ``dict`` in every respect but one, its deep copy is
    quick (SB3's ``DummyVecEnv`` deep-copies every env's info at every step, which took longer
    than the step itself).  Arrays are copied, numbers and strings kept, flat dicts of them
    rebuilt; anything else (what wrappers may add) goes through ``copy.deepcopy``."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict) -> Info:
        out = Info(self)
        memo[id(self)] = out
        for k, v in self.items():
            t = type(v)
            if t is np.ndarray and v.dtype != object:
                out[k] = v.copy()
            elif t is dict and all(type(x) in _ATOMIC for x in v.values()):
                out[k] = dict(v)
            elif t not in _ATOMIC:
                out[k] = copy.deepcopy(v, memo)
        return out


_ATOMIC = (float, int, str, bool, type(None))


def unbatch_info(info: dict, i: int = 0) -> Info:
    """Member ``i`` of a batched info dict (arrays -> rows / Python scalars)."""
    out = Info()
    for k, v in info.items():
        if type(v) is np.ndarray:
            out[k] = v[i] if v.ndim > 1 else str(v[i]) if k == "reason" else v.item(i)
        elif k == "reward_terms":
            out[k] = {n: t.item(i) for n, t in v.items()}
        elif k == "reason_detail":
            if i in v:
                out[k] = v[i]
        else:
            out[k] = v
    return out
