"""The batched simulation core shared by :class:`FlexSatEnv` (a batch of one) and
:class:`FlexSatVectorEnv` (a batch of N): tasks, actuator, physics, sensors, reward, termination.

There is one implementation of every step: the single env calls it with ``B = 1``.  Physics is
``model.step`` on the whole ``(B, nx)`` state array.

**Models and domain randomisation.**  One :class:`HybridModel` cannot hold per-env parameters, so
the core keeps a list of models: index 0 is nominal; with randomisation on, a pool of
``pool_size`` parameter draws (from ``pool_seed``, built lazily on first use); exact values given
through ``reset(options={"physics": ...})`` add (cached) models.  Each env carries a model index,
and a step loops over the *distinct* indices in use (at most ``pool_size`` groups, one batched
``model.step`` each), never over envs.

**Randomness.**  Every env owns a ``np.random.Generator`` (``np_random`` of the single env;
seeds ``seed + i`` in the vector env).  At reset an env draws, in this order: the pool index
(randomisation on), the task's initial condition, the gyro bias, then a block of
``NOISE_BLOCK`` rows of per-step random numbers (sensor noise, bias random walk, disturbances).
Each observation consumes one row; a fresh block is drawn from the env's generator when one is
used up.  So the single env and env ``i`` of a vector env consume identical streams and give the
same trajectories, and the hot path draws no random numbers per env.
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from flexsat_gym.dynamics import HybridModel, kernels, pyramid_wheels
from flexsat_gym.dynamics.integrators import SimulationDivergedError, describe_component
from flexsat_gym.dynamics.rotations import quat_multiply
from flexsat_gym.util.progress import CompileNotice

from . import step_kernels
from .actuator import Actuator, ThrusterValves, thruster_torque_capacity
from .config import PHYSICS_KEYS, SCALE_RANGE, EnvConfig
from .rewards import REWARD_TERMS, THRUSTER_TERMS, propellant_term
from .sensors import ObservationLayout, strain_map
from .tasks import make_task

__all__ = ["FlexSatCore", "DesignAPI", "NOISE_BLOCK", "RESET_OPTIONS", "MAX_ROTATION_PER_STEP",
           "left_product_matrix"]

#: steps of random numbers drawn per env and block (see the module docstring)
NOISE_BLOCK = 64
#: largest hub rotation per control step [rad], ``|omega| * dt``, before the episode ends with
#: ``"integrator_unstable"``: measured against the reference solver (docs/reliability.md), the
#: default step's tip error is 2 % at 0.4 rad per step, 6-54 % at 0.5, and it diverges at 0.55
MAX_ROTATION_PER_STEP = 0.4
#: keys accepted in ``reset(options=...)``
RESET_OPTIONS = ("physics", "state", "target")

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])

#: model entries shared by all cores of the process that ask for the same physics (spacecraft,
#: physical parameters, stiffening, dt, gauges, integrator): the 8 envs of
#: ``make_vec_env(id, n_envs=8)`` build the matrix exponentials once, and their steps stream one
#: set of propagator matrices through the CPU caches instead of 8 (about 6 % of an SB3 PPO step).
#: Models are not modified after construction, so sharing them changes no result.
_SHARED_MODELS: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def left_product_matrix(p: np.ndarray) -> np.ndarray:
    """(B, 4, 4) matrices L with ``L @ q = p ⊗ q`` (the product is linear in q), from
    ``quat_multiply`` on the unit quaternions.  The core keeps ``L(q_target*)`` per env, so the
    attitude error of a step costs one small matmul."""
    B = p.shape[0]
    E = np.eye(4)
    return np.stack([quat_multiply(p, np.broadcast_to(E[j], (B, 4))) for j in range(4)], axis=2)


# the kinds of core (single or batch physics driver, with or without reaction wheels) that
# stepped in this process: their
# kernels are compiled, so their resets and steps skip the compile notice
_WARM: set = set()


class _ModelEntry:
    """A model and what the hot path needs from it (computed once; never modified after)."""

    def __init__(self, model: HybridModel, stations, params: dict, method: str) -> None:
        self.model = model
        smap, self.gauge_labels = strain_map(model, stations)
        self.strain_map = np.ascontiguousarray(smap, dtype=np.float64)
        # the kernels' view of the model: strain map and the modal energy's Mee, K (C order),
        # with their column ranges of non-zeros
        mats = (self.strain_map, np.ascontiguousarray(model.inv.Mee, dtype=np.float64),
                np.ascontiguousarray(model.inv.K, dtype=np.float64))
        self.arrays = (*mats, step_kernels.column_ranges(*mats))
        self.params = params
        # the step's integrator (its matrix exponentials are built now, not on the first step)
        self.integrator = model.integrator(method=method)
        self.method = method


class FlexSatCore:
    """``B`` independent FlexSat environments with one configuration, stepped as one batch."""

    def __init__(self, config: EnvConfig, num_envs: int) -> None:
        self.cfg = cfg = config
        self.B = B = int(num_envs)
        self.dt = cfg.dt
        self.task = make_task(cfg.task)
        #: the reaction wheels added to the spacecraft (actuator.kind "reaction_wheels")
        self.wheels = pyramid_wheels() if cfg.actuator.kind == "reaction_wheels" else ()
        #: whether the reaction-control thrusters are added (actuator.kind "thrusters")
        self.thrusters = cfg.actuator.kind == "thrusters"
        self._entries: list[_ModelEntry] = []
        self._param_rows = np.zeros((0, len(PHYSICS_KEYS)))   # entry -> params, for params_batch
        self._keys: dict[tuple, int] = {}
        self.nominal = self._model_for({})
        m = self.model
        self.nx, self.N = m.nx, m.n_elastic
        rc = cfg.randomization
        if rc.enabled:
            r = np.random.default_rng(rc.pool_seed)
            self._pool_params = [
                {k: float(r.uniform(*getattr(rc, k))) for k in PHYSICS_KEYS}
                for _ in range(rc.pool_size)]
        else:
            self._pool_params = []
        self._pool_index: dict[int, int] = {}
        self.layout = ObservationLayout(cfg.sensors, m)
        sc = cfg.sensors
        self._use = {n: (n in self.layout) for n in ("gyro", "attitude", "strain",
                                                     "previous_action", "true_state")}
        self._rn = self._noise_columns(sc.noise, m.n_wheels)
        self.n_normal = self._rn["task"].stop
        self.n_uniform = self.task.n_uniform
        # packed parameters of the compiled sensors, divergence check and reward terms
        self._P, self._I = step_kernels.pack(cfg, self.layout, m, self._rn, MAX_ROTATION_PER_STEP)
        # batch state
        self.x = np.tile(m.state(), (B, 1))
        self.model_idx = np.zeros(B, dtype=np.intp)
        self.q_target = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (B, 1))
        self._Lt = np.tile(np.eye(4), (B, 1, 1))       # left product by q_target*
        self.gyro_bias = np.zeros((B, 3))
        self.actuator = self._make_actuator(m)
        self.propellant = np.zeros(B)     # propellant used since the reset [kg] (thrusters)
        #: the action width: 3 body axes, or one command per reaction wheel
        self.n_action = self.actuator.n
        self.prev_action = np.zeros((B, self.n_action))
        self.dist_bias = np.zeros((B, 3))
        self.steps = np.zeros(B, dtype=np.int64)
        self._blockN = np.zeros((B, NOISE_BLOCK, self.n_normal))
        self._blockU = np.zeros((B, NOISE_BLOCK, self.n_uniform))
        self._ptr = np.full(B, NOISE_BLOCK, dtype=np.intp)
        self._groups: list | None = None
        self._all = np.arange(B)
        self._active_all = np.ones(B, dtype=np.bool_)
        self._no_reason = np.full(B, "", dtype=object)

    def action_space(self) -> spaces.Space:
        """One env's action space: ``Box(-1, 1, (n,))`` (body torque, wheel commands),
        ``MultiBinary(n)`` (thrusters on/off) or ``Box(0, 1, (n,))`` (thruster duty cycles)."""
        if self.thrusters and self.actuator.on_off:
            return spaces.MultiBinary(self.n_action)
        lo = 0.0 if self.thrusters else -1.0
        return spaces.Box(lo, 1.0, (self.n_action,), dtype=np.float32)

    def validate_action(self, action, shape: tuple[int, ...]) -> np.ndarray:
        """The checked float64 action of the actuator kind (``ValueError`` naming the expected
        space otherwise)."""
        return self.actuator.validate(action, shape)

    @property
    def reward_terms(self) -> tuple[str, ...]:
        """The names of ``info["reward_terms"]``: :data:`REWARD_TERMS`, and the propellant term
        with thrusters."""
        return REWARD_TERMS + (THRUSTER_TERMS if self.thrusters else ())

    def _make_actuator(self, m: HybridModel):
        """The actuator stages for ``actuator.kind``: :class:`Actuator` (body torque, wheel
        commands) or :class:`ThrusterValves` (with the thrusters' torque capacity per axis)."""
        cfg = self.cfg
        if self.thrusters:
            ta = m.thruster_arrays
            valves = ThrusterValves(cfg.actuator, cfg.dt, self.B, ta.min_on_time)
            #: the thrusters' full-thrust torques about O (n, 3) [N m], undeformed levers
            self.thruster_torques = np.cross(ta.r, ta.force)
            duty = valves.pulse_time / cfg.dt if valves.on_off else 1.0   # the largest duty
            valves.body_max_torque = thruster_torque_capacity(self.thruster_torques) * duty
            return valves
        wa = m.wheel_arrays
        return Actuator(cfg.actuator, cfg.dt, self.B, wa.max_torque if m.n_wheels else None,
                        wa.axes if m.n_wheels else None)

    def _noise_columns(self, noise: bool, n_wheels: int) -> dict[str, slice]:
        """The columns of the per-step random numbers: [gyro noise (3), bias walk (3), attitude
        noise (3), strain noise (n_strain), wheel tachometer noise (n_wheels), task normals]
        (the sensor noises only with ``noise`` on and the channel observed)."""
        o = 0
        rn: dict[str, slice] = {}
        if noise:
            for name, n, used in (("gyro", 3, self._use["gyro"]), ("bias", 3, self._use["gyro"]),
                                  ("attitude", 3, self._use["attitude"]),
                                  ("strain", self.layout.n_strain, self._use["strain"]),
                                  ("wheel_speed", n_wheels, n_wheels > 0)):
                if used:
                    rn[name] = slice(o, o + n)
                    o += n
        rn["task"] = slice(o, o + self.task.n_normal)
        return rn

    @property
    def noise_columns(self) -> dict[str, slice]:
        """Columns of an env's row of standard-normal random numbers (one row per step) that
        each noise source reads: ``"gyro"``, ``"bias"`` (the gyro bias random walk),
        ``"attitude"``, ``"strain"`` (present only with ``sensors.noise`` on and the channel
        observed) and ``"task"`` (the task's disturbance draws)."""
        return dict(self._rn)

    # ----------------------------------------------------------------- models
    @property
    def model(self) -> HybridModel:
        """The nominal model (the one used without randomisation)."""
        return self._entries[self.nominal].model

    def model_of(self, i: int) -> HybridModel:
        """The model env ``i`` currently runs on."""
        return self._entries[int(self.model_idx[i])].model

    def params_of(self, i: int) -> dict:
        """Physical parameters of env ``i``'s model (the four randomised quantities)."""
        return dict(self._entries[int(self.model_idx[i])].params)

    def params_batch(self, idx) -> dict[str, np.ndarray]:
        """:meth:`params_of` of envs ``idx`` at once: each parameter a (len(idx),) array."""
        rows = self._param_rows[self.model_idx[idx]]
        return {k: rows[:, j] for j, k in enumerate(PHYSICS_KEYS)}

    def _model_for(self, params: Mapping) -> int:
        bad = [k for k in params if k not in PHYSICS_KEYS]
        if bad:
            raise ValueError(f"reset options['physics']: unknown key {bad[0]!r}; expected any of "
                             f"{', '.join(PHYSICS_KEYS)}")
        full = {"bending_stiffness_scale": 1.0, "mass_per_length_scale": 1.0,
                "hub_inertia_scale": 1.0, "damping_ratio": None}
        lo, hi = SCALE_RANGE
        for k, v in params.items():
            ok = isinstance(v, (int, float, np.floating, np.integer)) and \
                not isinstance(v, (bool, np.bool_)) and np.isfinite(float(v)) and (
                    0 <= v < 1 if k == "damping_ratio" else lo <= v <= hi)
            if not ok:
                exp = "a number in [0, 1)" if k == "damping_ratio" else f"a number in [{lo:g}, {hi:g}]"
                raise ValueError(f"reset options['physics'][{k!r}]: expected {exp}, found {v!r}")
            full[k] = float(v)
        key = tuple(full[k] for k in PHYSICS_KEYS)
        if key not in self._keys:
            cfg = self.cfg
            shared = (cfg.spacecraft, key, cfg.geometric_stiffening, cfg.dt,
                      cfg.sensors.strain_stations, cfg.integrator, cfg.actuator.kind)
            entry = _SHARED_MODELS.get(shared)
            if entry is None:
                try:   # finite scales can still overflow the beam data (e.g. 1e304 x stiffness)
                    sc = cfg.spacecraft.to_spacecraft(
                        stiffness_scale=full["bending_stiffness_scale"],
                        mass_scale=full["mass_per_length_scale"],
                        inertia_scale=full["hub_inertia_scale"], damping_ratio=full["damping_ratio"],
                        wheels=self.wheels, thrusters=self.thrusters)
                    model = HybridModel(sc, geometric_stiffening=cfg.geometric_stiffening, dt=cfg.dt)
                    if full["damping_ratio"] is None:
                        full["damping_ratio"] = [a.damping_ratio for a in sc.appendages][0]
                    entry = _ModelEntry(model, cfg.sensors.strain_stations, full, cfg.integrator)
                except (ValueError, FloatingPointError) as exc:
                    raise ValueError(f"reset options['physics']: {dict(params)!r} gives no usable "
                                     f"spacecraft: {exc}") from exc
                _SHARED_MODELS[shared] = entry
            self._entries.append(entry)
            self._keys[key] = len(self._entries) - 1
            self._param_rows = np.vstack([self._param_rows,
                                          [entry.params[k] for k in PHYSICS_KEYS]])
        return self._keys[key]

    def _pool_model(self, j: int) -> int:
        if j not in self._pool_index:
            self._pool_index[j] = self._model_for(self._pool_params[j])
        return self._pool_index[j]

    def groups(self):
        """[(model index, env indices or slice(None))]: envs that share a model."""
        if self._groups is None:
            u = np.unique(self.model_idx)
            if len(u) == 1:
                self._groups = [(int(u[0]), slice(None))]
            else:
                self._groups = [(int(k), np.flatnonzero(self.model_idx == k)) for k in u]
        return self._groups

    # ----------------------------------------------------------------- reset
    def reset(self, idx: Sequence[int], rngs: Sequence[np.random.Generator],
              options: Mapping | None = None):
        """Reset envs ``idx`` (env ``idx[j]`` draws from ``rngs[j]``); returns their (obs, info)."""
        if self._warm_key in _WARM:
            return self._reset(idx, rngs, options)
        with self._compile_notice(step_kernels.sense, *self._wheel_kernels):
            return self._reset(idx, rngs, options)

    @property
    def _warm_key(self) -> tuple:
        """What a first step compiles depends on: the physics driver and the wheel kernels."""
        return self._path_key(), bool(self.wheels)

    @property
    def _wheel_kernels(self) -> tuple:
        """The env kernels only a core with reaction wheels calls."""
        return (step_kernels.wheel_info,) if self.wheels else ()

    def _path_key(self) -> bool:
        """Which physics driver this core's steps use: the batch one (True) or the single one."""
        return self.B >= kernels.PARALLEL_MIN_BATCH

    def _compile_notice(self, *env_kernels) -> CompileNotice:
        """A notice on stderr while numba compiles what the first reset or step of this kind of
        core needs (the first run on a machine; silent when its cache holds the code).  The
        physics driver counts in the estimate only: whether a step uses the batch or the
        single-state driver depends on its model groups, and the driver has its own notice."""
        driver = kernels.run_parallel if self._path_key() else kernels.run
        name = "run_parallel" if self._path_key() else "run"
        pairs = [(k, step_kernels.COMPILE_SECONDS[k.__name__]) for k in env_kernels]
        return CompileNotice("the physics and env kernels", pairs,
                             also=[(driver, kernels.COMPILE_SECONDS[name])])

    def _reset(self, idx, rngs, options):
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"reset options: expected a dict (keys {', '.join(RESET_OPTIONS)}), found "
                            f"{type(options).__name__}: {options!r}")
        options = dict(options or {})
        if not isinstance(options.get("physics", {}), Mapping):
            raise TypeError(f"reset options['physics']: expected a dict of {', '.join(PHYSICS_KEYS)}, "
                            f"found {options['physics']!r}")
        bad = [k for k in options if k not in RESET_OPTIONS]
        if bad:
            raise ValueError(f"reset options: unknown key {bad[0]!r}; expected any of "
                             f"{', '.join(RESET_OPTIONS)}")
        fixed = self._model_for(options["physics"]) if "physics" in options else None
        state = self._option_vector(options, "state", self.nx)
        if state is not None:
            state = self._check_state(state)
        target = self._option_vector(options, "target", 4)
        sc = self.cfg.sensors
        idx = np.asarray(idx, dtype=np.intp)
        for i, rng in zip(idx, rngs, strict=True):
            if fixed is not None:
                k = fixed
            elif self._pool_params:
                k = self._pool_model(int(rng.integers(len(self._pool_params))))
            else:
                k = self.nominal
            self.model_idx[i] = k
            x0, qt, db = self.task.initial(rng, self._entries[k].model)
            self.x[i] = x0 if state is None else state
            self.q_target[i] = qt if target is None else target / np.linalg.norm(target)
            self.dist_bias[i] = db
            self.gyro_bias[i] = (rng.normal(0.0, 1.0, 3) * sc.gyro_bias_std
                                 if sc.noise and self._use["gyro"] else 0.0)
            self._refill(i, rng)
        self._groups = None
        self._Lt[idx] = left_product_matrix(self.q_target[idx] * _CONJ)
        self.prev_action[idx] = 0.0
        self.steps[idx] = 0
        self.actuator.reset(idx)
        self.propellant[idx] = 0.0
        rn, _ = self._rows(idx)
        meas = self._measure(idx, rn)
        info = self._info(idx, meas, np.zeros((len(idx), 3)),
                          {k: np.zeros(len(idx)) for k in self.reward_terms},
                          np.full(len(idx), "", dtype=object))
        return meas["obs"], info

    @staticmethod
    def _option_vector(options, key, n):
        if key not in options or options[key] is None:
            return None
        try:
            raw = np.asarray(options[key])
            items = raw.reshape(-1).tolist() if raw.dtype.kind == "O" else []
            numeric = raw.dtype.kind in "iuf" or (raw.dtype.kind == "O" and all(
                isinstance(e, (int, float)) and not isinstance(e, bool) for e in items))
            v = np.asarray(raw, dtype=float).reshape(-1) if numeric else np.zeros(0)
        except (TypeError, ValueError):   # bools and complex numbers are no state either
            v = np.zeros(0)
        # a target quaternion is normalised: it must be clearly non-zero (a subnormal one gives a
        # NaN observation), and it is pre-scaled by its largest element so 1e300s do not overflow
        big = float(np.max(np.abs(v), initial=0.0)) if v.shape == (n,) else 0.0
        if v.shape != (n,) or not np.all(np.isfinite(v)) or (key == "target" and not big > 1e-6):
            raise ValueError(f"reset options[{key!r}]: expected {n} finite numbers"
                             f"{' (a non-zero quaternion)' if key == 'target' else ''}, "
                             f"found {options[key]!r}")
        return v / big if key == "target" else v

    def _check_state(self, v: np.ndarray) -> np.ndarray:
        """A reset state ``options["state"]``: its attitude quaternion is normalised here, so it
        must be clearly non-zero (a zero quaternion would give a NaN observation)."""
        sl = self.model.sl_att
        qn = float(np.linalg.norm(v[sl]))
        if not qn > 1e-6:
            raise ValueError(f"reset options['state']: the attitude quaternion (elements "
                             f"{sl.start}:{sl.stop}, scalar first) must be non-zero (it is normalised), "
                             f"found {v[sl].tolist()}")
        v = v.copy()
        v[sl] /= qn
        return v

    def _refill(self, i: int, rng: np.random.Generator) -> None:
        bN, bU = self._draw_block(rng)
        if bN is not None:
            self._blockN[i] = bN
        if bU is not None:
            self._blockU[i] = bU
        self._ptr[i] = 0

    def _draw_block(self, rng: np.random.Generator):
        """A fresh block of random numbers from ``rng``: (normals (NOISE_BLOCK, n_normal) or
        None, uniforms (NOISE_BLOCK, n_uniform) or None), in the order the env draws them."""
        bN = rng.standard_normal((NOISE_BLOCK, self.n_normal)) if self.n_normal else None
        bU = rng.random((NOISE_BLOCK, self.n_uniform)) if self.n_uniform else None
        return bN, bU

    def upcoming_disturbances(self, i: int, n: int, rng: np.random.Generator) -> np.ndarray:
        """The disturbance torque [N m], shape (n, 3), that the task applies to env ``i`` over its
        next ``n`` steps, exactly as :meth:`step` will draw it: the rest of the env's current
        block of random numbers, then the blocks a copy of its generator ``rng`` (the one passed
        to :meth:`step` for env ``i``) will give.  Nothing of the env is consumed or changed.
        Zeros for a task without random disturbances.  A privileged read (the oracle's)."""
        if self.task.n_normal + self.task.n_uniform == 0:
            return np.zeros((n, 3))
        rng = copy.deepcopy(rng)
        bN, bU, p = self._blockN[i], self._blockU[i], int(self._ptr[i])
        rowsN, rowsU = [], []
        for _ in range(n):
            if p >= NOISE_BLOCK:
                newN, newU = self._draw_block(rng)
                bN = bN if newN is None else newN
                bU = bU if newU is None else newU
                p = 0
            rowsN.append(bN[p])
            rowsU.append(bU[p])
            p += 1
        rn, ru = np.array(rowsN), np.array(rowsU)
        bias = np.tile(self.dist_bias[i], (n, 1))
        return self.task.disturbance(rn[:, self._rn["task"]], ru, bias, self.dt)

    def _rows(self, idx, rngs=None):
        """Consume one row of random numbers for envs ``idx`` (refilling used-up blocks)."""
        if idx is self._all and rngs is not None:     # every env steps (no autoresets)
            rn, ru = np.empty((self.B, self.n_normal)), np.empty((self.B, self.n_uniform))
            while (i := step_kernels.take_rows(self._ptr, self._blockN, self._blockU, rn, ru)) >= 0:
                self._refill(i, rngs[i])               # once per NOISE_BLOCK steps per env
            return rn, ru
        p = self._ptr[idx]
        if rngs is not None and (p >= NOISE_BLOCK).any():   # once per NOISE_BLOCK steps per env
            for j in np.flatnonzero(p >= NOISE_BLOCK):
                self._refill(int(idx[j]), rngs[int(idx[j])])
            p = self._ptr[idx]
        self._ptr[idx] = p + 1
        return self._blockN[idx, p], self._blockU[idx, p]

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray, rngs: Sequence[np.random.Generator],
             active: np.ndarray | None = None):
        """Advance all envs by one control step (see :meth:`_step`)."""
        if self._warm_key in _WARM:
            return self._step(action, rngs, active)
        with self._compile_notice(step_kernels.actuate, step_kernels.post_step, *self._wheel_kernels):
            out = self._step(action, rngs, active)
        _WARM.add(self._warm_key)
        return out

    def _step(self, action, rngs, active):
        """Advance all envs by one control step with validated actions (B, 3) in [-1, 1].

        ``active``: envs that really step (the others are about to be reset by the vector env's
        next-step autoreset: their random streams are left untouched).  Returns
        ``(obs, reward, terminated, info)`` for the whole batch.

        After the physics, one compiled call per model group (:func:`step_kernels.post_step`) checks
        for divergence, senses and computes the reward terms; only the wording of the reasons
        of ended episodes is Python."""
        B = self.B
        idx = self._all if active is None else np.flatnonzero(active)
        rn, ru = self._rows(idx, rngs)
        if active is not None:          # rows for the whole batch, zeros where inactive
            full_n = np.zeros((B, self.n_normal))
            full_u = np.zeros((B, self.n_uniform))
            full_n[idx], full_u[idx] = rn, ru
            rn, ru = full_n, full_u
        tq = self.actuator.apply(action)
        dist = self.task.disturbance(rn[:, self._rn["task"]], ru, self.dist_bias, self.dt)
        x = self.x
        groups = self.groups()
        xn = self._step_models(groups, x, tq, dist)
        prev, self.prev_action = self.prev_action, action.copy()
        obs = np.empty((B, self.layout.size), dtype=np.float32)
        err, strain = np.empty((B, 3)), np.empty((B, self.layout.n_strain))
        energy, fastest, reward = np.empty(B), np.empty(B), np.empty(B)
        status = np.empty(B, dtype=np.int64)
        terms = np.empty((step_kernels.N_TERMS, B))
        act = self._active_all if active is None else active
        flagged = 0
        for k, g in groups:
            flagged += step_kernels.post_step(
                self._all if isinstance(g, slice) else g, xn, x, act, self._Lt, rn,
                self.gyro_bias, self.prev_action, prev, self.actuator.torque, self.actuator.max_torque,
                *self._entries[k].arrays, self._P, self._I, self.steps, obs, err, strain,
                energy, fastest, status, terms, reward)
        self.x = xn
        terms = dict(zip(REWARD_TERMS, terms, strict=True))
        if self.thrusters:
            reward = self._propellant(tq, act, terms, reward)
        reason = self._no_reason.copy()
        detail: dict = {}
        if flagged:                   # an episode ends, or a reward came out non-finite
            terminated = self._reasons(status, fastest, strain, reason, detail)
            if (status & step_kernels.BAD_REWARD).any():   # a non-finite reward never leaves the env
                reward = self._finite_reward(terms, (status & step_kernels.BAD_REWARD) != 0,
                                             terminated, reason, detail)
                obs = np.nan_to_num(obs, nan=0.0, posinf=self.cfg.sensors.obs_clip,
                                    neginf=-self.cfg.sensors.obs_clip)
        else:
            terminated = np.zeros(B, dtype=bool)
        info = self._info(self._all, {"err": err, "energy": energy, "strain": strain},
                          dist if dist is not None else np.zeros((B, 3)), terms, reason)
        info["fastest_rate"] = fastest
        if detail:
            info["reason_detail"] = detail
        return obs, reward, terminated, info

    def _propellant(self, on_time: np.ndarray, active: np.ndarray, terms: dict,
                    reward: np.ndarray) -> np.ndarray:
        """Book the propellant of the step's on-times (B, n) [s] and add its reward term."""
        used = (on_time @ self.model.thruster_arrays.mass_flow) * active
        self.propellant += used
        terms["propellant"] = propellant_term(self.cfg.reward, used)
        return reward + terms["propellant"]

    def _step_models(self, groups, x: np.ndarray, command: np.ndarray,
                     dist: np.ndarray | None) -> np.ndarray:
        """The states after one control step under the actuator's ``command`` (B, n) (body
        torques or reaction-wheel commands [N m], or thruster on-times [s]) plus the disturbance
        torques ``dist`` (B, 3) [N m] (None: none): ``model.step`` of each model group."""
        body = not (self.wheels or self.thrusters)
        total = command if body else np.zeros((x.shape[0], 3))
        total = total if dist is None else total + dist
        kw = {} if body else {"wheel_torque" if self.wheels else "thrust_on_time": command}
        if len(groups) == 1:
            return self._step_group(self._entries[groups[0][0]], x, total, kw)
        xn = np.empty_like(x)
        for k, g in groups:
            xn[g] = self._step_group(self._entries[k], x[g], total[g],
                                     {n: v[g] for n, v in kw.items()})
        return xn

    def _wheel_info(self, x: np.ndarray, command: np.ndarray) -> dict:
        """``info`` entries of the reaction wheels in states ``x`` (B, nx) under the applied
        motor commands ``command`` (B, n_wheels) [N m] (also ``wheel_torque``), from one
        compiled call (:func:`step_kernels.wheel_info`): ``wheel_speed`` (B, n_wheels) true
        rotor speeds relative to the hub [rad/s] (Eq. W1), ``wheel_momentum`` (B, n_wheels)
        [N m s], ``wheel_clipped`` (B,) int: how many wheels the speed limit stops from taking
        their command (Eq. W2), and ``torque`` (B, 3): the motor torques' reaction on the hub
        ``-A^T tau_w`` [N m] (Eq. 15b' without friction and the gyroscopic ``omega x (A h)``)."""
        B = x.shape[0]
        speed, clipped, body = np.empty((B, len(self.wheels))), np.empty(B, np.int64), np.empty((B, 3))
        step_kernels.wheel_info(x, command, self._P, self._I, speed, clipped, body)
        return {"torque": body, "wheel_torque": command, "wheel_speed": speed,
                "wheel_momentum": x[:, self.model.sl_wheels].copy(), "wheel_clipped": clipped}

    @staticmethod
    def _step_group(entry: _ModelEntry, x: np.ndarray, u: np.ndarray, kw: dict) -> np.ndarray:
        """``model.step`` of a group (its cached integrator); a member whose step diverges (the
        kernel raises :class:`SimulationDivergedError`) comes back as NaN rows, the others are
        stepped.  ``kw``: the reaction-wheel commands (``wheel_torque``, (B, n_wheels) [N m]) or
        the thruster on-times (``thrust_on_time``, (B, n) [s]), or nothing."""
        if "thrust_on_time" in kw:
            def step(x, u, thrust_on_time):
                return entry.model.step(x, u, thrust_on_time=thrust_on_time, method=entry.method)
        else:
            step = entry.integrator.step
        try:
            return step(x, u, **kw)
        except SimulationDivergedError:
            out = np.full_like(x, np.nan)
            for r in range(len(x)):    # only after a divergence: find the member(s)
                try:
                    out[r] = step(x[r:r + 1], u[r:r + 1], **{n: v[r:r + 1] for n, v in kw.items()})[0]
                except SimulationDivergedError:
                    pass
            return out

    def _reasons(self, status: np.ndarray, fastest: np.ndarray, strain: np.ndarray,
                 reason: np.ndarray, detail: dict) -> np.ndarray:
        """``reason`` / ``detail`` of the envs whose ``status`` (from :func:`step_kernels.post_step`)
        ends the episode; returns ``terminated`` (B,).

        Numerical divergence of the fixed-step integrator, reason ``"integrator_unstable"``
        (not a physical failure): a non-finite stepped state, or a hub rate ``|omega|`` turning
        more than :data:`MAX_ROTATION_PER_STEP` rad per step, where the explicit part of the
        exponential integrator is unstable (measured in docs/reliability.md); the env keeps its
        last trusted state.  Structural limit, reason ``"structural_limit"``: the true strain
        at a gauge exceeds ``reward.max_strain``."""
        C = step_kernels
        for i in np.flatnonzero(status & (C.BAD_NONFINITE | C.BAD_FAST)):
            t = self.steps[i] * self.dt     # self.steps already counts this step
            reason[i] = "integrator_unstable"
            if status[i] & C.BAD_NONFINITE:
                what = describe_component(self.model_of(i), int(status[i] >> C.STATUS_SHIFT))
                detail[i] = (f"the integrator diverged: the state became non-finite at t = {t:.6g} s "
                             f"({what}); the last finite state is kept")
            else:
                detail[i] = (f"the integrator is unstable at t = {t:.6g} s: the hub rate "
                             f"{fastest[i]:.4g} rad/s turns {fastest[i] * self.dt:.3g} rad per step "
                             f"of {self.dt:g} s, beyond the {MAX_ROTATION_PER_STEP:g} rad per step "
                             f"where the fixed-step integrator is stable; the motion would be "
                             f"numerical, not physical (use a smaller dt)")
        over = (status & C.BAD_STRAIN) != 0
        if over.any():
            labels = self._entries[self.nominal].gauge_labels
            for i in np.flatnonzero(over):
                j = int(np.argmax(np.abs(strain[i])))
                reason[i] = "structural_limit"
                detail[i] = (f"strain {strain[i, j] * 1e6:.4g} microstrain at gauge "
                             f"{labels[j]} exceeds the allowable "
                             f"{self.cfg.reward.max_strain * 1e6:.4g} microstrain")
        return (status & (C.BAD_NONFINITE | C.BAD_FAST | C.BAD_STRAIN)) != 0

    def _finite_reward(self, terms: dict, bad, terminated, reason, detail):
        """Envs ``bad`` whose reward came out non-finite (a state the physics could not
        represent, e.g. from ``reset(options={"state": ...})``): their non-finite terms are set
        to 0, the episode terminates with ``"integrator_unstable"`` and the termination
        penalty."""
        for t in terms.values():
            t[bad & ~np.isfinite(t)] = 0.0
        terminated |= bad
        terms["termination"][bad] = -self.cfg.reward.termination_penalty
        for i in np.flatnonzero(bad):
            if reason[i] != "integrator_unstable":
                reason[i] = "integrator_unstable"
                detail[i] = ("the reward became non-finite (state values beyond what the "
                             "physics can represent); the episode ends")
        return sum(terms.values())

    # ----------------------------------------------------------------- sensing
    def _measure(self, idx: np.ndarray, rn: np.ndarray) -> dict:
        """Observation and true quantities of envs ``idx`` in their current states (random
        numbers ``rn``, a row per env): :func:`step_kernels.sense` per model group."""
        n = len(idx)
        obs = np.empty((n, self.layout.size), dtype=np.float32)
        err, strain, energy = np.empty((n, 3)), np.empty((n, self.layout.n_strain)), np.empty(n)
        mi = self.model_idx[idx]
        for k in np.unique(mi):
            rows = np.flatnonzero(mi == k)
            step_kernels.sense(idx[rows], rows, self.x, self._Lt, rn, self.gyro_bias,
                           self.prev_action, *self._entries[k].arrays, self._P, self._I, obs,
                           err, strain, energy)
        return {"obs": obs, "err": err, "strain": strain, "energy": energy}

    def _info(self, idx, meas, dist, terms, reason) -> dict:
        if idx is self._all:
            def rows(a):
                return a.copy()
        else:
            def rows(a):
                return a[idx]                          # (fancy indexing copies)
        out = {
            "state": rows(self.x),
            "reward_terms": terms,
            "reason": reason,
            "attitude_error": meas["err"],
            "target_attitude": rows(self.q_target),
            "torque": None if self.wheels else rows(self.actuator.torque),
            "disturbance_torque": dist,
            "elastic_energy": meas["energy"],
            "strain": meas["strain"],
            "time": rows(self.steps) * self.dt,
            "model_index": rows(self.model_idx),
        }
        if self.wheels:    # "torque" is the wheels' reaction on the hub
            out.update(self._wheel_info(out["state"], rows(self.actuator.torque)))
        if self.thrusters:
            out.update(self._thruster_info(rows))
        return out

    def _thruster_info(self, rows) -> dict:
        """``info`` entries of the thrusters: ``torque`` (B, 3) their torque about O averaged over
        the step [N m] (undeformed levers), ``thruster_on_time`` (B, n) [s], ``thruster_dropped``
        (B,) the commands under the minimum on-time left unfired, ``propellant_used`` (B,) since
        the reset [kg]."""
        v = self.actuator
        return {"torque": rows(v.torque) @ self.thruster_torques, "thruster_on_time": rows(v.on_time),
                "thruster_dropped": rows(v.dropped), "propellant_used": rows(self.propellant)}


class DesignAPI:
    """What classical-controller design needs from an env, shared by the single env (one
    member, ``_members = 0``) and the vector env (all members, ``_members = slice(None)``).
    Needs ``self.core``."""

    core: FlexSatCore
    _members: int | slice

    @property
    def state(self) -> np.ndarray:
        """Copy of the true state(s): (nx,) for the single env, (N, nx) for the vector env
        (layout: ``flexsat_gym.dynamics.model``)."""
        return self.core.x[self._members].copy()

    @property
    def target_attitude(self) -> np.ndarray:
        """Target quaternion(s) of the episode(s), scalar first, body -> inertial."""
        return self.core.q_target[self._members].copy()

    @property
    def max_torque(self) -> np.ndarray:
        """Per-axis torque [N m] of action +1 (with reaction wheels: per wheel)."""
        return self.core.actuator.max_torque.copy()

    @property
    def body_max_torque(self) -> np.ndarray:
        """The largest body torque [N m] about each body axis (3,): ``max_torque``, or with
        reaction wheels what the wheels can exert together."""
        return self.core.actuator.body_max_torque.copy()

    @property
    def nominal_model(self) -> HybridModel:
        """The model without randomisation (built from ``config.spacecraft``)."""
        return self.core.model

    def observation_layout(self) -> dict:
        """{channel name: Channel(slice, unit, scale, noise_std, labels, description)};
        ``obs[..., ch.slice] * ch.scale`` is the sensed value in ``ch.unit``."""
        return dict(self.core.layout.channels)
