# Hyperparameters of rlad_sac for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format:
# one entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of RLADSAC: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - D4RL protocol as run by CORL (Tarasov et al. 2022) and the paper's MuJoCo/Adroit tables: 1M gradient
#   steps, batch 256, Adam learning rate 3e-4, gamma 0.99, tau 0.005, 256x256 MLPs; evaluation every
#   5,000 steps over 10 episodes is the train CLI's default.
# - SAC-specific values (ent_coef auto, target_entropy auto) are SB3's defaults.
# - Pendulum (the embedded random-policy dataset): RL Zoo's tuned Pendulum-v1 values for SAC
#   (hyperparams/sac.yml: n_timesteps 20000, learning_rate 1e-3).
# One setting for every dataset family (no per-dataset search): the hopper datasets take a stronger actor penalty
# and a density of their better episodes (measured better on all three; docs: benchmarks page), the walker2d ones a
# stronger actor penalty and a smaller entropy coefficient (measured on medium and medium-replay; docs: benchmarks
# page), the halfcheetah ones lighter penalties when fine-tuned (measured on medium-replay; docs: fine-tuning page),
# every other entry differs from 'default' only in its dataset.

default: &rlad-sac-defaults
  # Online fine-tuning (--finetune-steps N): batches half dataset, half new transitions, one update per
  # environment step from the first step; the penalties keep their strength, on every row of a batch
  # (penalty_decay_steps=N decays them, online_penalty_scale=0 takes them off the agent's own transitions: docs'
  # fine-tuning page has both measured)
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1, penalty_decay_steps=0)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256])"
  # The recommended RLAD setting (benchmarks/penalty_sweep.py; docs: the RLAD method and benchmarks pages): the
  # detector's score as an actor penalty, on a behaviour density of atanh(a), without loss weights, a fixed
  # entropy coefficient (a learned one grows without bound once the penalty holds the policy narrower than SAC's
  # target entropy, and the critic's values follow it down), and observations standardized with the dataset's
  # mean and std (as TD3+BC does; it kept hopper-medium-expert from collapsing). The paper's weights-only form:
  # --algo rlad_sac_paper.
  detector: action_density
  detector_kwargs: "dict(atanh_actions=True)"
  weight_fn: 'none'
  actor_penalty: 0.1
  ent_coef: 0.05
  dataset_kwargs:
    normalize_observations: true

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
# Hopper: lambda = 1, and the density fitted on the best half of the episodes by return. With lambda 0.1 the policy
# swings between expert-like and medium-like returns from one evaluation to the next on medium-expert; the stronger
# pull to the data holds it, and a density of the better half pulls to the better gait (measured on all three).
# For other Hopper data: -params actor_penalty:1.0 detector_best_episodes:0.5
mini-d4rl/hopper/medium-v0: &rlad-sac-hopper
  <<: *rlad-sac-defaults
  actor_penalty: 1.0
  detector_best_episodes: 0.5
mini-d4rl/hopper/medium-replay-v0:
  <<: *rlad-sac-hopper
mini-d4rl/hopper/medium-expert-v0:
  <<: *rlad-sac-hopper
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

# Walker2d: lambda = 1 and ent_coef = 0.01. On walker2d-medium the critic ranks the policy's actions against the
# data's no better than chance (python -m sb3_rlad.analysis qrank) while the behaviour density's own mode, used as a
# policy, scores like BC: the stronger pull holds the policy at the density, and the smaller entropy coefficient
# keeps alpha log pi of the narrower policy (about 3 per step at 0.05, more than walker2d's reward) out of the
# bootstrapped values (measured on walker2d-medium and -medium-replay: docs' benchmarks page).
# For other Walker2d data: -params actor_penalty:1.0 ent_coef:0.01
mini-d4rl/walker2d/medium-v0: &rlad-sac-walker2d
  <<: *rlad-sac-defaults
  actor_penalty: 1.0
  ent_coef: 0.01
mini-d4rl/walker2d/medium-replay-v0:
  <<: *rlad-sac-walker2d
mini-d4rl/walker2d/medium-expert-v0:
  <<: *rlad-sac-walker2d
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

# HalfCheetah, fine-tuning: no penalty on the agent's own transitions, and the dataset rows' penalty decayed to 0 over
# the first 30,000 environment steps. Its episodes never end early, so the agent can leave the data without falling,
# and the penalties kept hold it near the medium-replay data's returns (docs: the fine-tuning page).
# For other HalfCheetah data: the same finetune_kwargs through -params "finetune_kwargs:dict(...)"
mini-d4rl/halfcheetah/medium-v0: &rlad-sac-halfcheetah
  <<: *rlad-sac-defaults
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1, penalty_decay_steps=30000, online_penalty_scale=0)"
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *rlad-sac-halfcheetah
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *rlad-sac-halfcheetah
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *rlad-sac-defaults
D4RL/pen/cloned-v2:
  <<: *rlad-sac-defaults
D4RL/hammer/human-v2:
  <<: *rlad-sac-defaults
D4RL/hammer/cloned-v2:
  <<: *rlad-sac-defaults
D4RL/door/human-v2:
  <<: *rlad-sac-defaults
D4RL/door/cloned-v2:
  <<: *rlad-sac-defaults
D4RL/relocate/human-v2:
  <<: *rlad-sac-defaults
D4RL/relocate/cloned-v2:
  <<: *rlad-sac-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *rlad-sac-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
