"""``--algo ars``: Augmented Random Search (Mania, Guy & Recht 2018, "Simple random search
provides a competitive approach to reinforcement learning", ARS V2-t) as sb3-contrib implements
it (:class:`sb3_contrib.ARS`: antithetic parameter perturbations, the top ``n_top`` directions,
the step scaled by the returns' std), with one change of how candidates are evaluated:

* **Common random numbers.**  In each iteration every candidate policy runs on the *same*
  ``n_eval_episodes`` training episodes (episode seeds drawn from the run's seed), so the
  difference of returns between the +delta and -delta candidates of a direction measures the
  policy, not the episode.  On the FlexSat vibration tasks the episode-to-episode spread of the
  return (the initial elastic energy is random) is a hundred times the differences between
  policies near a good controller; without paired episodes the search direction is noise.
* **Batched.**  All ``2 n_delta x n_eval_episodes`` episodes of an iteration run as one native
  vector env (:func:`flexsat_gym.agents.flexsat_envs.make_vec`), the candidates' linear policies applied as one
  batched product, instead of sb3-contrib's one ``evaluate_policy`` call per candidate.

Everything else is sb3-contrib's: the update (``_do_one_update``), the policies
(``LinearPolicy``, ``MlpPolicy``), ``learn``, saving and loading.  A model saved by this class
loads as a plain :class:`sb3_contrib.ARS` too (the evaluation is all that changed).

The agent-side transforms of the run (``residual``, ``observe_estimate``, ... :mod:`.wrappers`)
are applied to the batched episodes exactly as the training ``VecEnv`` applies them, and the
observation statistics of a ``VecNormalize`` (``normalize: true``) are updated from them, as
ARS V2 normalises its states.  Episodes count as ``env steps`` of the budget
(``--timesteps``): one iteration is ``2 n_delta x n_eval_episodes x`` (episode length) steps.
"""

from __future__ import annotations

import numpy as np

from .flexsat_envs import make_vec
from .wrappers import agent_io_from_hyperparams

try:
    from sb3_contrib import ARS
except ImportError:          # pragma: no cover - the train extra holds sb3-contrib
    ARS = object


class PairedARS(ARS):
    """:class:`sb3_contrib.ARS` whose candidates of an iteration share their episodes (common
    random numbers) and run batched on the native vector env.  ``env_id``, ``env_kwargs`` (of
    ``gym.make``) and ``io_hyperparams`` (the run's agent-side transforms) say how to build the
    batch; ``episode_seed`` seeds the draw of the training episodes (default: the run's seed)."""

    #: episode seeds of training iterations are drawn from [low, high): far from the
    #: evaluation seeds (1000..., 100000...)
    EPISODE_SEEDS = (10**6, 2**31 - 1)

    def __init__(self, policy, env, *, env_id: str | None = None, env_kwargs: dict | None = None,
                 io_hyperparams: dict | None = None, episode_seed: int | None = None, **kwargs) -> None:
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.io_hyperparams = dict(io_hyperparams or {})
        self.episode_seed = episode_seed
        self._episode_rng = None
        self._batch = None           # (venv, AgentIO) of the last iteration, reused while n holds
        super().__init__(policy, env, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        # the batch is rebuilt from these by whoever resumes training; a saved policy needs none
        return [*super()._excluded_save_params(), "env_id", "env_kwargs", "io_hyperparams",
                "episode_seed", "_episode_rng", "_batch", "weights", "delta_std_schedule"]

    def _batch_for(self, n: int):
        """The native vector env of ``n`` episodes and its agent-side transforms, built once and
        reused by later iterations (every episode is reset with its seed, and the transforms'
        base controller restarts at each episode start), so the LQG is designed once per run,
        not once per iteration."""
        if self._batch is not None and self._batch[0].num_envs == n:
            return self._batch
        self.close_batch()
        venv = make_vec(self.env_id, n, self.env_kwargs)
        steps = getattr(getattr(venv, "unwrapped", venv), "max_episode_steps", None)
        if not steps:
            venv.close()
            raise ValueError("ars: the batched evaluation needs episodes with a step limit "
                             "(env_kwargs max_episode_steps)")
        self._batch = (venv, agent_io_from_hyperparams(self.io_hyperparams, venv, steps))
        return self._batch

    def close_batch(self) -> None:
        if getattr(self, "_batch", None) is not None:
            self._batch[0].close()
            self._batch = None

    def _linear_maps(self, candidate_weights):
        """(K, a, F) weights and (K, a) biases of the candidates' linear policies."""
        import torch as th  # the train extra

        pol = self.policy
        if pol.__class__.__name__ != "ARSLinearPolicy":
            raise ValueError(f"ars: the batched evaluation supports policy LinearPolicy, found "
                             f"{pol.__class__.__name__}")
        net = pol.action_net[0]            # LinearPolicy: Sequential(Linear), outputs clipped
        Ws, bs = [], []
        scratch = [p.detach().clone() for p in pol.parameters()]
        for w in candidate_weights:
            th.nn.utils.vector_to_parameters(w.cpu(), pol.parameters())
            Ws.append(net.weight.detach().numpy().astype(np.float64).copy())
            bs.append(net.bias.detach().numpy().astype(np.float64).copy() if net.bias is not None
                      else np.zeros(net.weight.shape[0]))
        th.nn.utils.vector_to_parameters(th.nn.utils.parameters_to_vector(scratch), pol.parameters())
        return np.stack(Ws), np.stack(bs)

    def candidate_returns(self, candidate_weights, seeds) -> np.ndarray:
        """(K, E) undiscounted returns of candidate k on episode seed e (one batched rollout)."""
        if self.env_id is None:
            raise ValueError("ars: env_id is needed to build the batched evaluation")
        W, b = self._linear_maps(candidate_weights)
        K, E = len(W), len(seeds)
        n = K * E
        venv, io = self._batch_for(n)
        Wn, bn = np.repeat(W, E, axis=0), np.repeat(b, E, axis=0)
        vn = self.get_vec_normalize_env()
        raw, _ = venv.reset(seed=[int(s) for s in np.tile(seeds, K)])
        start = np.ones(n, dtype=bool)
        alive = np.ones(n, dtype=bool)
        ret = np.zeros(n)
        length = np.zeros(n, dtype=np.int64)
        while alive.any():
            obs = io.observe(raw, start)
            if vn is not None:
                vn.obs_rms.update(obs[alive])
                obs = vn.normalize_obs(obs)
            a = np.clip(np.einsum("nij,nj->ni", Wn, obs.astype(np.float64)) + bn, -1.0, 1.0)
            raw, r, te, tr, _ = venv.step(io.act(a.astype(np.float32)))
            ret += np.where(alive, r, 0.0)
            length += alive
            alive &= ~(te | tr)
            start = np.zeros(n, dtype=bool)
        return ret.reshape(K, E), length.reshape(K, E)

    def evaluate_candidates(self, candidate_weights, callback, async_eval):
        import torch as th  # the train extra

        if async_eval is not None:
            raise ValueError("ars: the paired, batched evaluation runs in this process (no async_eval)")
        if self._episode_rng is None:
            s = self.seed if self.episode_seed is None else self.episode_seed
            self._episode_rng = np.random.default_rng([0 if s is None else int(s), 0xA125])
        seeds = self._episode_rng.integers(*self.EPISODE_SEEDS, size=self.n_eval_episodes)
        self.ep_info_buffer = []
        callback.on_rollout_start()
        R, L = self.candidate_returns(candidate_weights, seeds)
        for k in range(len(R)):
            self._mimic_monitor_wrapper(R[k], L[k])
        # the callbacks (periodic evaluation, checkpoints) see the policy these candidates were
        # drawn around, at the steps spent before them; then this iteration's steps count
        callback.on_step()
        self.num_timesteps += int(L.sum())
        callback.on_rollout_end()
        return th.as_tensor(R.sum(axis=1), dtype=th.float32, device=self.device)

    def learn(self, total_timesteps: int, *args, **kwargs):
        import torch as th  # the train extra

        # a loaded model (resumed training) rebuilds its search point from its policy
        if self.weights is None or len(self.weights) != sum(p.numel() for p in self.policy.parameters()):
            self.weights = th.nn.utils.parameters_to_vector(self.policy.parameters()).detach()
        try:
            return super().learn(total_timesteps, *args, **kwargs)
        finally:
            self.close_batch()
