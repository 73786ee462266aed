# Hyperparameters of rlad_td3 for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format:
# one entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of RLADTD3: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - D4RL protocol as run by CORL (Tarasov et al. 2022) and the paper's MuJoCo/Adroit tables: 1M gradient
#   steps, batch 256, Adam learning rate 3e-4, gamma 0.99, tau 0.005, 256x256 MLPs; evaluation every
#   5,000 steps over 10 episodes is the train CLI's default.
# - TD3-specific values (policy_delay 2, target_policy_noise 0.2, target_noise_clip 0.5) are TD3's and TD3+BC's.
# - Pendulum (the embedded random-policy dataset): RL Zoo's tuned Pendulum-v1 values for SAC
#   (hyperparams/sac.yml: n_timesteps 20000, learning_rate 1e-3).
# One setting for every dataset (no per-dataset search): an entry differs from 'default' only in its dataset.

default: &rlad-td3-defaults
  # Online fine-tuning (--finetune-steps N): batches half dataset, half new transitions, one update per
  # environment step from the first step; the penalties keep their strength
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1, penalty_decay_steps=0)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256])"
  # The RLAD terms: the class's defaults, the recommended setting (one rule for every dataset; docs: the RLAD page)

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *rlad-td3-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *rlad-td3-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *rlad-td3-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *rlad-td3-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *rlad-td3-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *rlad-td3-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *rlad-td3-defaults
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *rlad-td3-defaults
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *rlad-td3-defaults
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *rlad-td3-defaults
D4RL/pen/cloned-v2:
  <<: *rlad-td3-defaults
D4RL/hammer/human-v2:
  <<: *rlad-td3-defaults
D4RL/hammer/cloned-v2:
  <<: *rlad-td3-defaults
D4RL/door/human-v2:
  <<: *rlad-td3-defaults
D4RL/door/cloned-v2:
  <<: *rlad-td3-defaults
D4RL/relocate/human-v2:
  <<: *rlad-td3-defaults
D4RL/relocate/cloned-v2:
  <<: *rlad-td3-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *rlad-td3-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
