"""BEAR (Kumar et al. 2019) on SAC's networks."""

import math
from typing import Any, ClassVar, Literal, NamedTuple, TypeVar

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule

from sb3_rlad.bear.policies import BEARPolicy, BehaviourVAE, MlpPolicy
from sb3_rlad.common.distributions import actor_log_prob, sample_squashed_gaussian
from sb3_rlad.common.entropy import current_ent_coef, ent_coef_step
from sb3_rlad.common.fast_step import FunctionalAdam, StepOptimizer, descend, functional
from sb3_rlad.common.losses import weighted_ensemble_mse
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.update_terms import UpdateTerms, actor_loss, target_terms, with_statistics
from sb3_rlad.common.validation import is_share

MMDKernel = Literal["laplacian", "gaussian"]
SelfBEAR = TypeVar("SelfBEAR", bound="BEAR")


def mmd(samples_x: th.Tensor, samples_y: th.Tensor, kernel: MMDKernel = "laplacian", sigma: float = 20.0) -> th.Tensor:
    """
    Maximum mean discrepancy between two sample sets per batch row, as the BEAR references compute it
    (aviralkumar2907/BEAR algos.py, d3rlpy bear_impl.py): ``sqrt(mean k(x, x') + mean k(y, y') - 2 mean k(x, y) + 1e-6)``
    with the Laplacian kernel ``exp(-||x - y||_1 / (2 sigma))`` or the Gaussian ``exp(-||x - y||_2^2 / (2 sigma))``
    (sigma, not sigma^2, in the denominator, as in their code).

    :param samples_x: Shape (batch, n, dim)
    :param samples_y: Shape (batch, m, dim)
    :param kernel: ``"laplacian"`` or ``"gaussian"``
    :param sigma: The kernel's bandwidth
    :return: Shape (batch,)
    """

    def mean_kernel(x: th.Tensor, y: th.Tensor) -> th.Tensor:
        difference = x.unsqueeze(2) - y.unsqueeze(1)  # (batch, n, m, dim)
        distance = difference.abs().sum(-1) if kernel == "laplacian" else difference.pow(2).sum(-1)
        return th.exp(-distance / (2.0 * sigma)).mean(dim=(1, 2))

    squared = mean_kernel(samples_x, samples_x) + mean_kernel(samples_y, samples_y) - 2.0 * mean_kernel(samples_x, samples_y)
    return (squared + 1e-6).sqrt()


class BEAROptimizers(NamedTuple):
    """
    What a BEAR update steps its optimizers with (see :func:`~sb3_rlad.common.fast_step.descend`), in the order of
    its steps.

    :param vae: The behaviour VAE's
    :param critic: The critic's
    :param actor: The actor's
    :param ent_coef: The entropy coefficient's; None when the coefficient is fixed
    :param lagrange: The Lagrange multiplier's
    """

    vae: StepOptimizer
    critic: StepOptimizer
    actor: StepOptimizer
    ent_coef: StepOptimizer | None
    lagrange: StepOptimizer


class BEARNoise(NamedTuple):
    """
    The random numbers of one BEAR update, drawn before it (a compiled update takes them from outside its graph, in
    the eager step's order): the VAE's reparametrization, the sampled next actions, the MMD's policy and behaviour
    samples, and the policy's actions of the actor loss (None while warming up, when the eager step draws none).
    """

    vae: th.Tensor
    next_actions: th.Tensor
    mmd_policy: th.Tensor
    mmd_behaviour: th.Tensor
    actions: th.Tensor | None


class BEAR(OfflineAlgorithm, SAC):
    """
    BEAR ("Stabilizing Off-Policy Q-Learning via Bootstrapping Error Reduction", Kumar et al. 2019,
    https://arxiv.org/abs/1906.00949) trained offline.

    Every gradient step:

    1. Behaviour model: one step on the conditional VAE's loss ``mse + vae_kl_weight * KL`` on the batch's (s, a).
    2. Target: ``n_target_samples`` actions a'_i ~ pi(s'); ``v_i = lambda min_j Qtarget_j(s', a'_i) +
       (1 - lambda) max_j Qtarget_j(s', a'_i)``; ``a'* = argmax_i v_i`` (the action whose value the target uses, also
       the one the update's terms take); ``y = r + gamma (1 - d) (v* - ent_coef log pi(a'*|s'))``.
    3. Critic: ``sum_j mean_b[(Q_j(s_b, a_b) - y_b)^2]``.
    4. Actor: ``mean_b[ent_coef log pi(a~_b|s_b) - min_j Q_j(s_b, a~_b)] + mean_b[lagrange (MMD_b - mmd_threshold)]``,
       MMD between ``n_mmd_samples`` pre-tanh actions of pi(s_b) and of the VAE at s_b (the VAE's samples carry
       no gradient). For the first ``warmup_steps`` gradient steps the actor minimizes the MMD term alone (and
       the entropy coefficient is not updated).
    5. Lagrange multiplier: one Adam step on ``-lagrange * mean_b(MMD_b - mmd_threshold)`` over log lagrange (dual
       gradient ascent: it grows while the MMD is above the threshold), log lagrange clipped to ``log_lagrange_bounds``.
    6. Entropy coefficient (if learned, ``ent_coef="auto"``) and target networks: SB3's SAC.

    Defaults are one documented set for D4RL MuJoCo:
    d3rlpy's reproduction script (takuseno/d3rlpy ``reproductions/offline/bear.py``, commit 38c34b6): actor
    learning rate 1e-4, critic 3e-4, VAE 3e-4 with 750x750 layers and latent 2 x action_dim, Lagrange
    multiplier 1e-3 starting at 1, batch 256, 256x256 actor and critic, 2 critics, lambda 0.75, 10 target
    samples, 4 MMD samples, Laplacian kernel with sigma 20 (d3rlpy uses the Gaussian one for halfcheetah),
    threshold 0.05, 40,000 warm-start steps, 100 evaluation samples, no entropy term (temperature fixed at
    1e-20 there: ``ent_coef=0``), gamma 0.99, tau 0.005; VAE KL weight 0.5 and log lagrange clipped to [-5, 10]
    are d3rlpy's ``BEARConfig`` / ``bear_impl.py`` values. The same values are rail-berkeley/d4rl_evaluations'
    ``bear/examples/bear_hdf5_d4rl.py`` and ``rlkit/torch/sac/bear.py`` (which also uses the current policy, not
    a policy target, for the target actions).

    :param policy: The policy model to use (``MlpPolicy``: :class:`~sb3_rlad.bear.BEARPolicy`)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param learning_rate: The critic's learning rate (and the entropy coefficient's), a constant or a schedule
    :param actor_learning_rate: The actor's learning rate (constant)
    :param vae_learning_rate: The behaviour VAE's learning rate (constant)
    :param lagrange_learning_rate: The Lagrange multiplier's learning rate (constant)
    :param batch_size: Minibatch size
    :param tau: Soft update coefficient of the target critics
    :param gamma: Discount factor
    :param ent_coef: SAC's entropy coefficient: 0 (the references: no entropy term), a constant, or ``"auto"``
        (``"auto_0.1"``...) to learn it as SB3's SAC
    :param ensemble_lambda: lambda of the target's ``lambda min_j + (1 - lambda) max_j`` over the critics
    :param n_target_samples: Actions sampled at s' for the target (the best one is used)
    :param n_mmd_samples: Actions sampled from the policy and from the VAE per state for the MMD
    :param mmd_kernel: ``"laplacian"`` or ``"gaussian"``
    :param mmd_sigma: Bandwidth of the MMD kernel
    :param mmd_threshold: epsilon, the MMD the Lagrange multiplier holds the policy to
    :param lagrange_init: Initial value of the Lagrange multiplier
    :param log_lagrange_bounds: Range the log Lagrange multiplier is clipped to after each step
    :param warmup_steps: Gradient steps during which the actor minimizes the MMD term only
    :param vae_kl_weight: Weight of the KL term of the VAE loss
    :param policy_kwargs: :class:`~sb3_rlad.bear.BEARPolicy` arguments (net_arch, n_critics, vae_net_arch, vae_latent_dim,
        n_eval_samples, ...)
    :param kwargs: SAC's other arguments (target_update_interval, target_entropy, seed, device, verbose,
        tensorboard_log, ...); ``use_sde`` is refused
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    compilable = True
    policy: BEARPolicy
    vae: BehaviourVAE

    def __init__(
        self,
        policy: str | type[BEARPolicy],
        env: Any = None,
        *,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float = 1e-4,
        vae_learning_rate: float = 3e-4,
        lagrange_learning_rate: float = 1e-3,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        ent_coef: str | float = 0.0,
        ensemble_lambda: float = 0.75,
        n_target_samples: int = 10,
        n_mmd_samples: int = 4,
        mmd_kernel: MMDKernel = "laplacian",
        mmd_sigma: float = 20.0,
        mmd_threshold: float = 0.05,
        lagrange_init: float = 1.0,
        log_lagrange_bounds: tuple[float, float] = (-5.0, 10.0),
        warmup_steps: int = 40_000,
        vae_kl_weight: float = 0.5,
        **kwargs: Any,
    ):
        if mmd_kernel not in ("laplacian", "gaussian"):
            raise ValueError(f"mmd_kernel must be 'laplacian' or 'gaussian', got {mmd_kernel!r}")
        if not is_share(ensemble_lambda):
            raise ValueError(f"ensemble_lambda must be in [0, 1], got {ensemble_lambda!r}")
        for name, value in (("n_target_samples", n_target_samples), ("n_mmd_samples", n_mmd_samples)):
            if value < 1:
                raise ValueError(f"{name} must be at least 1, got {value}")
        if mmd_sigma <= 0 or lagrange_init <= 0 or warmup_steps < 0:
            raise ValueError(
                f"mmd_sigma and lagrange_init must be positive and warmup_steps non-negative, got "
                f"mmd_sigma={mmd_sigma}, lagrange_init={lagrange_init}, warmup_steps={warmup_steps}"
            )
        if kwargs.get("use_sde"):
            raise ValueError(f"{type(self).__name__} samples the Gaussian actor directly: use_sde must be False")
        self.actor_learning_rate = actor_learning_rate
        self.vae_learning_rate = vae_learning_rate
        self.lagrange_learning_rate = lagrange_learning_rate
        self.ensemble_lambda = ensemble_lambda
        self.n_target_samples = n_target_samples
        self.n_mmd_samples = n_mmd_samples
        self.mmd_kernel = mmd_kernel
        self.mmd_sigma = mmd_sigma
        self.mmd_threshold = mmd_threshold
        self.lagrange_init = lagrange_init
        self.log_lagrange_bounds = tuple(log_lagrange_bounds)
        self.warmup_steps = warmup_steps
        self.vae_kl_weight = vae_kl_weight
        super().__init__(
            policy, env, learning_rate=learning_rate, batch_size=batch_size, tau=tau, gamma=gamma, ent_coef=ent_coef, **kwargs
        )

    def _setup_model(self) -> None:
        # Before the networks' set-up, which fuses and steps every optimizer of the update
        self.log_lagrange = th.tensor(math.log(self.lagrange_init), device=self.device, requires_grad=True)
        self.lagrange_optimizer = th.optim.Adam([self.log_lagrange], lr=self.lagrange_learning_rate)
        super()._setup_model()

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.vae = self.policy.vae

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [*super()._optimizers(), self.vae.optimizer, self.lagrange_optimizer]

    def _update_adams(self) -> BEAROptimizers:
        return BEAROptimizers(
            vae=FunctionalAdam(self.vae.optimizer),
            critic=FunctionalAdam(self.critic.optimizer),
            actor=FunctionalAdam(self.actor.optimizer),
            ent_coef=functional(self.ent_coef_optimizer),
            lagrange=FunctionalAdam(self.lagrange_optimizer),
        )

    def _own_learning_rates(self) -> dict[th.optim.Optimizer, float]:
        """``learning_rate`` drives the critic and the entropy coefficient as in SAC; the others keep their constants."""
        return {
            self.actor.optimizer: self.actor_learning_rate,
            self.vae.optimizer: self.vae_learning_rate,
            self.lagrange_optimizer: self.lagrange_learning_rate,
        }

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "vae.optimizer", "lagrange_optimizer"], [*variables, "log_lagrange"]

    # The update

    def _gradient_step(self, data: ReplayBufferSamples) -> None:
        warming_up = self._n_updates < self.warmup_steps
        noise = self._draw_noise(data, warming_up)
        update = self._update if self._compiled_update is None else self._compiled_update
        losses, q_values = update(data, noise, self.update_terms, warming_up, self._step_optimizers())
        if self._n_updates % self.target_update_interval == 0:
            self.update_targets()
        self._n_updates += 1
        self.record_update(losses, q_values)

    def _draw_noise(self, data: ReplayBufferSamples, warming_up: bool) -> BEARNoise:
        """:return: The random numbers of :meth:`_update`, in the order of its steps"""
        (batch_size, action_dim), latent_dim = data.actions.shape, self.vae.latent_dim

        def normal(*shape: int) -> th.Tensor:
            return th.empty(*shape, device=self.device).normal_()

        return BEARNoise(
            vae=normal(batch_size, latent_dim),
            next_actions=normal(batch_size * self.n_target_samples, action_dim),
            mmd_policy=normal(batch_size, self.n_mmd_samples, action_dim),
            mmd_behaviour=normal(batch_size, self.n_mmd_samples, latent_dim),
            actions=None if warming_up else normal(batch_size, action_dim),
        )

    def _update(
        self,
        data: ReplayBufferSamples,
        noise: BEARNoise,
        terms: UpdateTerms | None,
        warming_up: bool,
        optimizers: BEAROptimizers,
    ) -> tuple[dict[str, th.Tensor], th.Tensor]:
        """
        Steps 1-5 of one batch (the class docstring).

        :param data: The batch
        :param noise: The update's random numbers (:meth:`_draw_noise`)
        :param terms: The terms a layer above adds (weights, penalties), or None: the algorithm's own update
        :param warming_up: Whether the actor minimizes the MMD term only (the first ``warmup_steps`` updates)
        :param optimizers: What the update steps its optimizers with
        :return: The detached losses and the critic's Q-values of the batch, shape (batch, n_critics)
        """
        vae_loss = self.vae.loss(data.observations, data.actions, self.vae_kl_weight, noise.vae)
        descend(vae_loss, optimizers.vae)

        with th.no_grad():
            target_q_values, next_actions = self._target(data, noise.next_actions)
            weights, target_penalty = target_terms(terms, data.next_observations, next_actions)
            if target_penalty is not None:
                # The penalty of the value at a'*, inside the discount: y = r + gamma (1 - d) (v(s', a'*) - penalty)
                target_q_values = target_q_values - (1 - data.dones) * self.gamma * target_penalty
        current_q_values = self.critic(data.observations, data.actions)
        critic_loss = weighted_ensemble_mse(current_q_values, target_q_values, weights)
        descend(critic_loss, optimizers.critic)

        losses = self._actor_and_lagrange_step(data, terms, weights, noise, warming_up, optimizers)
        losses.update(vae_loss=vae_loss.detach(), critic_loss=critic_loss.detach())
        return with_statistics(losses, terms), th.cat(current_q_values, dim=1).detach()

    def _target(self, data: ReplayBufferSamples, noise: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor]:
        """
        :param data: The batch
        :param noise: The standard normal draws of the sampled next actions, shape (batch * n_target_samples,
            action_dim); None: drawn here
        :return: The critic's target y, shape (batch, 1), and the next action ``a'*`` it bootstraps from
        """
        batch_size, n_samples = data.next_observations.shape[0], self.n_target_samples
        next_observations = data.next_observations.repeat_interleave(n_samples, dim=0)
        next_actions, next_log_prob = actor_log_prob(self.actor, data.next_observations, noise, n_samples)
        next_q_values = th.cat(self.critic_target(next_observations, next_actions), dim=1)
        lmbda = self.ensemble_lambda
        values = lmbda * next_q_values.min(dim=1).values + (1 - lmbda) * next_q_values.max(dim=1).values
        values, best = values.view(batch_size, n_samples).max(dim=1)
        rows = th.arange(batch_size, device=best.device)
        best_log_prob = next_log_prob.view(batch_size, n_samples)[rows, best]
        next_value = (values - current_ent_coef(self) * best_log_prob).unsqueeze(1)
        target_q_values = data.rewards + (1 - data.dones) * self.gamma * next_value
        return target_q_values, next_actions.view(batch_size, n_samples, -1)[rows, best]

    def _actor_and_lagrange_step(
        self,
        data: ReplayBufferSamples,
        terms: UpdateTerms | None,
        weights: th.Tensor | None,
        noise: BEARNoise,
        warming_up: bool,
        optimizers: BEAROptimizers,
    ) -> dict[str, th.Tensor]:
        """The actor's step (MMD term only while warming up) and the Lagrange multiplier's; return their losses."""
        observations = data.observations
        mean, log_std, _ = self.actor.get_action_dist_params(observations)
        policy_samples = mean.unsqueeze(1) + log_std.exp().unsqueeze(1) * noise.mmd_policy
        with th.no_grad():
            behaviour_samples = self.vae.sample_raw(observations, self.n_mmd_samples, noise.mmd_behaviour)
        distance = mmd(policy_samples, behaviour_samples, self.mmd_kernel, self.mmd_sigma)
        lagrange = self.log_lagrange.detach().exp()
        loss = (lagrange * (distance - self.mmd_threshold)).mean()
        losses: dict[str, th.Tensor] = {}
        if not warming_up:
            actions_pi, log_prob = sample_squashed_gaussian(mean, log_std, noise.actions)
            log_prob = log_prob.reshape(-1, 1)
            ent_coef = current_ent_coef(self)
            losses.update(ent_coef_step(self, log_prob, optimizers.ent_coef))
            min_qf_pi = th.cat(self.critic(observations, actions_pi), dim=1).min(dim=1, keepdim=True).values
            objective = ent_coef * log_prob - min_qf_pi
            loss = loss + actor_loss(terms, objective, min_qf_pi, observations, actions_pi, weights)
            losses["ent_coef"] = ent_coef.mean()
        descend(loss, optimizers.actor)

        lagrange_loss = -(self.log_lagrange.exp() * (distance.detach() - self.mmd_threshold)).mean()
        descend(lagrange_loss, optimizers.lagrange)
        with th.no_grad():
            self.log_lagrange.clamp_(*self.log_lagrange_bounds)
        losses.update(actor_loss=loss.detach(), mmd=distance.detach().mean(), lagrange=lagrange,
                      lagrange_loss=lagrange_loss.detach())  # fmt: skip
        return losses

    def learn(
        self: SelfBEAR,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "BEAR",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBEAR:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
