from typing import Any, cast

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from sb3_rlad import OfflineReplayBuffer, OfflineTD3, ReBRAC
from sb3_rlad.common.offline_buffer import SamplesWithNextActions
from sb3_rlad.common.policies import LayerNormCritic

from helpers import Bandit, bandit_dataset, small_net

QUICK: dict[str, Any] = {"batch_size": 64, "seed": 0, "device": "cpu", "learning_rate": 1e-3}


def make(dataset: OfflineReplayBuffer, **kwargs: Any) -> ReBRAC:
    return ReBRAC("MlpPolicy", Bandit(), dataset=dataset, **{**QUICK, "policy_kwargs": small_net(), **kwargs})


def two_episodes() -> OfflineReplayBuffer:
    """Rows 0-2: an episode that terminates; rows 3-4: one cut by the time limit."""
    actions = np.linspace(-0.8, 0.8, 5, dtype=np.float32)[:, None]
    return OfflineReplayBuffer.from_arrays(
        observations=np.arange(10, dtype=np.float32).reshape(5, 2) / 10, actions=actions, rewards=np.ones(5),
        next_observations=np.arange(10, dtype=np.float32).reshape(5, 2) / 10, terminations=np.array([0, 0, 1, 0, 0]),
        truncations=np.array([0, 0, 0, 0, 1]), observation_space=spaces.Box(-1, 1, (2,)), action_space=spaces.Box(-1, 1, (1,)),
        device="cpu",
    )  # fmt: skip


def test_the_next_actions_are_the_episodes_next_rows() -> None:
    dataset = two_episodes()
    actions = dataset.actions.numpy().ravel()
    np.testing.assert_array_equal(dataset.next_actions.numpy().ravel(), actions[[1, 2, 2, 4, 4]])
    th.manual_seed(3)
    indices = th.randint(5, (8,))
    th.manual_seed(3)
    batch = dataset.sample_with_next_actions(8)  # the same draws as sample()
    np.testing.assert_array_equal(batch.actions.numpy().ravel(), actions[indices])
    np.testing.assert_array_equal(batch.next_actions.numpy().ravel(), actions[[1, 2, 2, 4, 4]][indices])


def test_without_its_penalties_the_critic_update_is_td3s_bit_for_bit() -> None:
    """Betas 0, no LayerNorm and no Q normalization, the actor never updated (its delay exceeds the run): the
    critic and target networks of ReBRAC and OfflineTD3 on the same data and seed are equal to the bit."""
    dataset = bandit_dataset(noise=0.3, n=500)
    same = {**QUICK, "policy_kwargs": small_net(), "policy_delay": 1000}
    td3 = OfflineTD3("MlpPolicy", Bandit(), dataset=dataset, **same).learn(30)
    rebrac = ReBRAC("MlpPolicy", Bandit(), dataset=dataset, actor_beta=0, critic_beta=0, normalize_q=False,
                    **{**same, "policy_kwargs": small_net(critic_layer_norm=False)})  # fmt: skip
    rebrac.learn(30)
    for ours, theirs in zip(rebrac.policy.state_dict().values(), td3.policy.state_dict().values(), strict=True):
        assert th.equal(ours, theirs)
    assert not th.equal(
        rebrac.critic.qf0[0].weight, ReBRAC("MlpPolicy", Bandit(), dataset=dataset, **QUICK).critic.qf0[0].weight
    )


def test_the_actor_loss_and_the_target_penalty_are_the_papers() -> None:
    model = make(bandit_dataset(noise=0.3, n=500), actor_beta=0.3, critic_beta=0.7)
    th.manual_seed(0)
    batch = cast(ReplayBufferSamples, model.dataset.sample_with_next_actions(64))
    pi = model.actor(batch.observations)
    q = th.min(th.cat(model.critic(batch.observations, pi), dim=1), dim=1).values
    expected = (0.3 * ((pi - batch.actions) ** 2).sum(dim=1) - q / q.abs().mean().detach()).mean()
    assert th.allclose(model._actor_loss(batch, None, None), expected)
    next_actions = batch.actions.flip(0)
    plain = OfflineTD3._next_value(model, batch, next_actions)
    data_next_actions = cast(SamplesWithNextActions, batch).next_actions
    penalty = 0.7 * ((next_actions - data_next_actions) ** 2).sum(dim=1, keepdim=True)
    assert th.allclose(model._next_value(batch, next_actions), plain - penalty)


def test_the_defaults_are_the_recipes() -> None:
    model = ReBRAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.3, n=300), device="cpu")
    assert (model.batch_size, model.learning_rate, model.policy_delay, model.tau, model.gamma) == (1024, 1e-3, 2, 0.005, 0.99)
    assert (model.actor_beta, model.critic_beta, model.normalize_q) == (0.01, 0.01, True)
    widths = [layer.out_features for layer in model.critic.q_networks[0].children() if isinstance(layer, nn.Linear)]
    assert widths == [256, 256, 256, 1] and isinstance(model.critic, LayerNormCritic)


@pytest.mark.parametrize("name", ["actor_beta", "critic_beta"])
@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), "0.1"])
def test_bad_betas_are_refused_by_name(name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=f"^{name} must be a finite number >= 0 .*, got {value!r}$"):
        make(bandit_dataset(noise=0.3, n=100), **{name: value})


def test_rebrac_is_not_fine_tuned_online() -> None:
    with pytest.raises(NotImplementedError, match="ReBRAC cannot be fine-tuned online: its critic penalty needs"):
        make(bandit_dataset(noise=0.3, n=100)).finetune(10, Bandit())
