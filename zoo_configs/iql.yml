# iql: IQL, for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: IQL's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - IQL (arXiv:2110.06169), its authors' configs/mujoco_config.py: expectile 0.7, beta 3.0, max_weight 100.
# - Also theirs: 1M steps, batch 256, Adam 3e-4 (actor, critics, V), the actor's cosine decay to 0 over the run.
# - Also theirs: gamma 0.99, tau 0.005, 256x256 MLPs, raw observations.
# - MuJoCo entries: rewards scaled by 1000 / (max - min episode return), the authors' (reward_scale return_range).
# - Adroit entries: beta 0.5 and raw rewards, the authors' configs/kitchen_config.py (its actor dropout: not here).
# - Pendulum entry: 20000 steps and learning rate 1e-3, as td3.yml's, raw rewards.
# No per-dataset search: an entry differs from its domain's entry only in its dataset.

default: &iql-defaults
  # --finetune-steps N: half of each batch from the dataset (RLPD's symmetric sampling), one update per step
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
