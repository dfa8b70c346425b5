"""Recordings name a policy object by its label/name attribute (else its type)."""

from flexsat_gym.viz.rollout import resolve_policy


class _Labelled:
    label = "ppo+residual_pd(x0.05)"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


class _Named:
    name = "lqr"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


class _Plain:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


def test_policy_objects_are_named_by_label_then_name_then_type():
    assert resolve_policy(_Labelled(), env=None)[1] == "ppo+residual_pd(x0.05)"
    assert resolve_policy(_Named(), env=None)[1] == "lqr"
    assert resolve_policy(_Plain(), env=None)[1] == "_Plain"
