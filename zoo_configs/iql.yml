# Hyperparameters of iql (IQL) for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format: one
# entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of IQL: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - IQL (Kostrikov et al. 2021, arXiv:2110.06169, and github.com/ikostrikov/implicit_q_learning,
#   configs/mujoco_config.py): expectile 0.7, beta (inverse temperature) 3.0, advantage weights clipped at
#   100, 1M gradient steps, batch 256, Adam learning rate 3e-4 (actor, critics and V), the actor's cosine-decayed
#   to 0 over the run, gamma 0.99, tau 0.005, 256x256 MLPs, raw observations, and for the MuJoCo tasks rewards
#   scaled by 1000 / (max - min episode return): dataset_kwargs reward_scale return_range.
# - Adroit: the authors' configs/kitchen_config.py (used for Kitchen and Adroit): beta 0.5 and raw rewards;
#   its actor dropout 0.1 is not implemented here.
# - Pendulum (the embedded random-policy dataset): 20000 steps and learning rate 1e-3 as td3.yml's entry
#   (RL Zoo's tuned Pendulum-v1 values for SAC), raw rewards.
# Untuned: no per-dataset search was run; an entry differs from its domain's defaults only in its dataset.

default: &iql-defaults
  # Online fine-tuning (--finetune-steps N): batches half dataset, half new transitions, one update per
  # environment step from the first step
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  expectile: 0.7
  beta: 3.0
  max_weight: 100.0
  actor_lr_schedule: 'cosine'
  policy_kwargs: "dict(net_arch=[256, 256])"

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0: &iql-mujoco
  <<: *iql-defaults
  dataset_kwargs:
    reward_scale: 'return_range'
mini-d4rl/hopper/medium-replay-v0:
  <<: *iql-mujoco
mini-d4rl/hopper/medium-expert-v0:
  <<: *iql-mujoco
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *iql-mujoco
mini-d4rl/walker2d/medium-replay-v0:
  <<: *iql-mujoco
mini-d4rl/walker2d/medium-expert-v0:
  <<: *iql-mujoco
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *iql-mujoco
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *iql-mujoco
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *iql-mujoco
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2: &iql-adroit
  <<: *iql-defaults
  beta: 0.5
D4RL/pen/cloned-v2:
  <<: *iql-adroit
D4RL/hammer/human-v2:
  <<: *iql-adroit
D4RL/hammer/cloned-v2:
  <<: *iql-adroit
D4RL/door/human-v2:
  <<: *iql-adroit
D4RL/door/cloned-v2:
  <<: *iql-adroit
D4RL/relocate/human-v2:
  <<: *iql-adroit
D4RL/relocate/cloned-v2:
  <<: *iql-adroit

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *iql-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
