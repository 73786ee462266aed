"""Conservative Q-Learning, CQL(H) (Kumar et al. 2020) on SAC."""

import math
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate

from sb3_rlad.common.distributions import SquashedGaussianActor, actor_log_prob, squashed_gaussian_log_prob
from sb3_rlad.common.fast_step import FunctionalAdam
from sb3_rlad.common.offline import DatasetLike
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.soft_actor_critic import UpdateNoise
from sb3_rlad.common.update_terms import UpdateTerms
from sb3_rlad.sac import OfflineSAC

SelfCQL = TypeVar("SelfCQL", bound="CQL")

# The bound on the Lagrange multiplier alpha' of the authors' code and CORL
MAX_ALPHA_PRIME = 1e6


def data_log_prob(actor: SquashedGaussianActor, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """
    :param actor: An SB3 squashed Gaussian actor
    :param observations: Shape (batch, obs_dim)
    :param actions: Actions in [-1, 1] (the dataset's), shape (batch, action_dim)
    :return: log pi(actions|observations), shape (batch, 1)
    """
    mean, log_std, kwargs = actor.get_action_dist_params(observations)
    if actor.use_sde:
        return actor.action_dist.proba_distribution(mean, log_std, **kwargs).log_prob(actions).reshape(-1, 1)
    return squashed_gaussian_log_prob(mean, log_std, actions).reshape(-1, 1)


class CQL(OfflineSAC):
    """
    Conservative Q-Learning, the CQL(H) variant on SAC: "Conservative Q-Learning for Offline Reinforcement
    Learning" (Kumar et al. 2020, https://arxiv.org/abs/2006.04779), trained offline.

    The critic loss is SAC's Bellman loss plus the conservative term of each critic j,
    ``alpha_cql * mean_b[logsumexp_k(Q_j(s_b, a_k) - log mu(a_k)) - Q_j(s_b, a_b)]``: the log-sum-exp (temperature 1)
    runs over ``cql_n_actions`` uniform actions (mu = 0.5^action_dim), as many actions of the current policy at
    s_b and as many of the policy at s'_b, all evaluated at s_b, each importance-weighted by its density (log pi
    for the policy's, detached). This is the authors' ``min_q_version=3`` (github.com/aviralkumar2907/CQL) as
    CORL's ``algorithms/offline/cql.py`` runs it (importance sampling on, no max-backup, no difference clipping).

    ``lagrange_threshold`` tau turns on the Lagrange variant: the coefficient becomes ``alpha' * alpha_cql`` with
    ``alpha' = clip(exp(log alpha'), 0, 1e6)`` learned by its own Adam (learning rate ``learning_rate``) on
    ``-alpha' alpha_cql (gap - tau)`` (the gap averaged over the critics, detached), which raises alpha' while
    the gap exceeds tau; log alpha' starts at 1 as in CORL (the authors' code: 0).

    Differences from the references: the updates run in SB3's SAC order (entropy coefficient, critic, then the
    actor on the updated critic; CORL and the authors update the actor first); the critic loss is SB3's
    ``1/2 sum_j`` of the per-critic losses (the references sum them: the same ratio of the two terms); the
    networks are SB3's SAC networks, 256x256 MLPs by default (the authors' and CORL's have three hidden layers
    of 256, orthogonal initialization and their own log-std parametrization).

    Defaults are CORL's D4RL MuJoCo configs (``configs/offline/cql/*/*_v2.yaml``): alpha_cql 10, 10 sampled
    actions, critic learning rate 3e-4, actor (and entropy coefficient) learning rate 3e-5, batch 256, tau 0.005,
    gamma 0.99, automatic entropy tuning with target entropy -action_dim (SB3's "auto"), no entropy in the
    backup, no behaviour-cloning warm start (``bc_steps`` 0; the authors' script uses 40000 and notes it makes
    little difference), fixed alpha (CORL's Adroit configs use the Lagrange variant, alpha_cql 1, tau 5). The
    authors' MuJoCo script differs: Lagrange with tau 5 and alpha_cql 1, actor learning rate 1e-4.
    Observations normalized with the dataset's mean and std, as CORL does, are a dataset transform: a dataset
    given here as Minari id(s) is loaded with ``normalize_observations=True``.

    ``compile_update`` compiles SAC's update with these hooks, the sampled actions' random numbers drawn before it;
    the Lagrange step (one scalar) follows it eagerly, and the warm start and the rest of the run are one graph each.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` (normalized observations: see above) or Minari dataset id(s)
    :param cql_alpha: Weight alpha_cql of the conservative term (with the Lagrange variant, a factor of alpha')
    :param cql_n_actions: Actions sampled per state from each of the three proposals
    :param lagrange_threshold: Target tau of the gap for the Lagrange variant; None: fixed ``cql_alpha``
    :param backup_entropy: Subtract ``alpha log pi(a'|s')`` in the Bellman target (SAC's soft backup)
    :param bc_steps: Number of first gradient steps whose actor loss is behaviour cloning,
        ``mean_b[alpha log pi(a~_b|s_b) - log pi(a_b|s_b)]``, instead of SAC's
    :param learning_rate: Learning rate of the critic (and of alpha'); a constant or a schedule
    :param actor_learning_rate: Learning rate of the actor and of the entropy coefficient
    :param batch_size: Minibatch size
    :param tau: Soft update coefficient of the target networks
    :param gamma: Discount factor
    :param kwargs: SAC's other arguments (ent_coef, target_entropy, target_update_interval, policy_kwargs,
        seed, device, verbose, tensorboard_log, ...) and ``fused_optimizers``
    """

    def __init__(
        self,
        policy: Any,
        env: Any = None,
        *,
        dataset: DatasetLike | None = None,
        cql_alpha: float = 10.0,
        cql_n_actions: int = 10,
        lagrange_threshold: float | None = None,
        backup_entropy: bool = False,
        bc_steps: int = 0,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | Schedule = 3e-5,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        **kwargs: Any,
    ):
        if cql_alpha < 0:
            raise ValueError(f"cql_alpha must be >= 0, got {cql_alpha}")
        if cql_n_actions < 1:
            raise ValueError(f"cql_n_actions must be >= 1, got {cql_n_actions}")
        if bc_steps < 0:
            raise ValueError(f"bc_steps must be >= 0, got {bc_steps}")
        if dataset is not None and not isinstance(dataset, OfflineReplayBuffer):
            dataset = OfflineReplayBuffer.from_minari(dataset, kwargs.get("device", "auto"), normalize_observations=True)
        self.cql_alpha = cql_alpha
        self.cql_n_actions = cql_n_actions
        self.lagrange_threshold = lagrange_threshold
        self.backup_entropy = backup_entropy
        self.bc_steps = bc_steps
        self.actor_learning_rate = actor_learning_rate
        self.log_alpha_prime: th.Tensor | None = None
        self.alpha_prime_optimizer: th.optim.Adam | None = None
        self._cloning_behaviour = bc_steps > 0
        super().__init__(
            policy,
            env,
            dataset=dataset,
            learning_rate=learning_rate,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            **kwargs,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        for optimizer in self._actor_optimizers():
            update_learning_rate(optimizer, self.actor_lr_schedule(1.0))
        if self.lagrange_threshold is not None:
            self.log_alpha_prime = th.ones((), device=self.device, requires_grad=True)
            self.alpha_prime_optimizer = th.optim.Adam(
                [self.log_alpha_prime], lr=self.lr_schedule(1.0), fused=self.fused_optimizers
            )
            self._alpha_prime_adam = FunctionalAdam(self.alpha_prime_optimizer)

    # Learning rates: the critic and alpha' follow learning_rate, the actor and the entropy coefficient actor_learning_rate

    def _actor_optimizers(self) -> list[th.optim.Optimizer]:
        """:return: The optimizers on ``actor_learning_rate``: the actor's and the entropy coefficient's"""
        return [self.actor.optimizer] + ([] if self.ent_coef_optimizer is None else [self.ent_coef_optimizer])

    def _optimizers(self) -> list[th.optim.Optimizer]:
        optimizers = super()._optimizers()
        return optimizers if self.alpha_prime_optimizer is None else [*optimizers, self.alpha_prime_optimizer]

    def _own_learning_rates(self) -> dict[th.optim.Optimizer, float]:
        actor_learning_rate = self.actor_lr_schedule(self._current_progress_remaining)
        self.logger.record("train/actor_learning_rate", actor_learning_rate)
        return dict.fromkeys(self._actor_optimizers(), actor_learning_rate)

    # The gradient step: SAC's, with CQL's target, critic loss and warm start, then the Lagrange step

    def _run_update(self, data: ReplayBufferSamples) -> tuple[dict[str, th.Tensor], th.Tensor]:
        # A Python flag: a compiled update has one graph for the warm start and one for the rest
        self._cloning_behaviour = self._n_updates < self.bc_steps
        losses, q_values = super()._run_update(data)
        if self.lagrange_threshold is not None:
            losses["alpha_prime_loss"] = self._lagrange_step(losses["cql_gap"])
        return losses, q_values

    def _draw_noise(self, data: ReplayBufferSamples) -> UpdateNoise:
        """:return: SAC's draws, then those of the sampled actions: uniform, the policy's at s, the policy's at s'"""
        noise = super()._draw_noise(data)
        batch_size, action_dim = data.actions.shape
        uniform = th.empty(batch_size, self.cql_n_actions, action_dim, device=self.device).uniform_(-1, 1)
        policy_noise = [th.empty(batch_size * self.cql_n_actions, action_dim, device=self.device).normal_() for _ in range(2)]
        return noise._replace(critic=(uniform, *policy_noise))

    def _target_q_values(
        self,
        data: ReplayBufferSamples,
        next_actions: th.Tensor,
        next_log_prob: th.Tensor,
        ent_coef: th.Tensor,
        target_penalty: th.Tensor | None,
    ) -> th.Tensor:
        """The Bellman target, with the entropy term only if ``backup_entropy``."""
        backup_ent_coef = ent_coef if self.backup_entropy else th.zeros_like(ent_coef)
        return super()._target_q_values(data, next_actions, next_log_prob, backup_ent_coef, target_penalty)

    def _critic_loss(
        self,
        data: ReplayBufferSamples,
        current_q_values: tuple[th.Tensor, ...],
        target_q_values: th.Tensor,
        weights: th.Tensor | None,
        noise: tuple[th.Tensor, ...],
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """
        The Bellman loss (weighted by ``weights`` if any) plus ``1/2 sum_j coefficient * gap_j``; logs ``cql_gap`` (the gap
        averaged over the critics, detached: the Lagrange step's input) and, with the Lagrange variant, ``alpha_prime``.
        """
        bellman_loss, logs = super()._critic_loss(data, current_q_values, target_q_values, weights, noise)
        gaps = self.conservative_gaps(data, current_q_values, noise)
        logs["cql_gap"] = gaps.detach().mean()
        coefficient: float | th.Tensor = self.cql_alpha
        if self.log_alpha_prime is not None:
            alpha_prime = self.log_alpha_prime.detach().exp().clamp(0.0, MAX_ALPHA_PRIME)
            coefficient = self.cql_alpha * alpha_prime
            logs["alpha_prime"] = alpha_prime
        return bellman_loss + 0.5 * coefficient * gaps.sum(), logs

    def conservative_gaps(
        self, data: ReplayBufferSamples, current_q_values: tuple[th.Tensor, ...], noise: tuple[th.Tensor, ...] | None = None
    ) -> th.Tensor:
        """
        :param data: The batch
        :param current_q_values: Every critic's Q(s, a) of the batch, each of shape (batch, 1)
        :param noise: The sampled actions' random numbers (:meth:`_draw_noise`); None: drawn here
        :return: Per critic j, ``mean_b[logsumexp_k(Q_j(s_b, a_k) - log mu(a_k)) - Q_j(s_b, a_b)]`` over the
            sampled actions a_k (uniform, pi(s_b), pi(s'_b)), shape (n_critics,)
        """
        n_actions = self.cql_n_actions
        batch_size, action_dim = data.actions.shape
        with th.no_grad():
            if noise is None:
                uniform_actions = th.empty(batch_size, n_actions, action_dim, device=self.device).uniform_(-1, 1)
                current_noise = next_noise = None
            else:
                uniform_actions, current_noise, next_noise = noise
            current_actions, current_log_prob = actor_log_prob(self.actor, data.observations, current_noise, n_actions)
            next_actions, next_log_prob = actor_log_prob(self.actor, data.next_observations, next_noise, n_actions)
        actions = th.cat(
            [uniform_actions, current_actions.view(batch_size, n_actions, -1), next_actions.view(batch_size, n_actions, -1)],
            dim=1,
        )
        log_density = th.cat(
            [
                th.full((batch_size, n_actions), -action_dim * math.log(2.0), device=self.device),
                current_log_prob.view(batch_size, n_actions),
                next_log_prob.view(batch_size, n_actions),
            ],
            dim=1,
        )
        observations = data.observations.repeat_interleave(3 * n_actions, 0)
        sampled_q = th.cat(self.critic(observations, actions.view(-1, action_dim)), dim=1)  # (batch * 3n, n_critics)
        sampled_q = sampled_q.T.reshape(-1, batch_size, 3 * n_actions)
        data_q = th.cat(current_q_values, dim=1).T  # (n_critics, batch)
        return (th.logsumexp(sampled_q - log_density, dim=2) - data_q).mean(dim=1)

    def _lagrange_step(self, gap: th.Tensor) -> th.Tensor:
        """
        One Adam step of log alpha' on ``-alpha' alpha_cql (gap - tau)``, after the update that used alpha'.

        :param gap: The detached gap of this batch, averaged over the critics
        :return: The detached loss
        """
        assert self.log_alpha_prime is not None and self.lagrange_threshold is not None
        alpha_prime = self.log_alpha_prime.exp().clamp(0.0, MAX_ALPHA_PRIME)
        alpha_prime_loss = -alpha_prime * self.cql_alpha * (gap - self.lagrange_threshold)
        self._alpha_prime_adam.descend(alpha_prime_loss)
        return alpha_prime_loss.detach()

    def _actor_loss(
        self,
        data: ReplayBufferSamples,
        actions_pi: th.Tensor,
        log_prob: th.Tensor,
        ent_coef: th.Tensor,
        terms: UpdateTerms | None,
        weights: th.Tensor | None,
    ) -> th.Tensor:
        """SAC's actor loss, or behaviour cloning during the first ``bc_steps`` updates."""
        if not self._cloning_behaviour:
            return super()._actor_loss(data, actions_pi, log_prob, ent_coef, terms, weights)
        log_prob_data = data_log_prob(self.actor, data.observations, data.actions)
        return (ent_coef * log_prob - log_prob_data).mean()

    # Saving: alpha' and its optimizer go with the other torch parameters; the actor's schedule is rebuilt

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        if self.alpha_prime_optimizer is None:
            return state_dicts, variables
        return [*state_dicts, "alpha_prime_optimizer"], [*variables, "log_alpha_prime"]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor_lr_schedule", "log_alpha_prime", "alpha_prime_optimizer",
                "_alpha_prime_adam", "_cloning_behaviour"]  # fmt: skip

    def learn(
        self: SelfCQL,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "CQL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfCQL:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
