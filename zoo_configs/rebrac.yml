# Hyperparameters of rebrac (ReBRAC) for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format:
# one entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of ReBRAC: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - ReBRAC (Tarasov et al. 2023, arXiv:2305.09836) as CORL runs it (algorithms/offline/rebrac.py): 1M gradient
#   steps, Adam learning rate 1e-3 (actor and critic), batch 1024, 3x256 networks, LayerNorm in the critic,
#   gamma 0.99, tau 0.005, policy_delay 2, target noise 0.2 clipped at 0.5, Q-normalized actor loss.
# - actor_beta and critic_beta: the paper's per-dataset D4RL MuJoCo values (CORL's
#   configs/offline/rebrac/<env>/<dataset>_v2.yaml), on the local datasets of the same D4RL names; 'default' is
#   the median of those values (0.01, 0.01).
# - Observations standardized with the dataset's mean and std (d3rlpy's ReBRAC reproduction).
# - Pendulum (the embedded random-policy dataset): 20000 steps as td3.yml's entry.

default: &rebrac-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  batch_size: 1024
  gamma: 0.99
  tau: 0.005
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  normalize_q: true
  actor_beta: 0.01
  critic_beta: 0.01
  policy_kwargs: "dict(net_arch=[256, 256, 256], critic_layer_norm=True)"
  dataset_kwargs:
    normalize_observations: true

# === The paper's D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *rebrac-defaults
  actor_beta: 0.01
  critic_beta: 0.01
mini-d4rl/hopper/medium-replay-v0:
  <<: *rebrac-defaults
  actor_beta: 0.05
  critic_beta: 0.5
mini-d4rl/hopper/medium-expert-v0:
  <<: *rebrac-defaults
  actor_beta: 0.1
  critic_beta: 0.01
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]
mini-d4rl/walker2d/medium-v0:
  <<: *rebrac-defaults
  actor_beta: 0.05
  critic_beta: 0.1
mini-d4rl/walker2d/medium-replay-v0:
  <<: *rebrac-defaults
  actor_beta: 0.05
  critic_beta: 0.01
mini-d4rl/walker2d/medium-expert-v0:
  <<: *rebrac-defaults
  actor_beta: 0.01
  critic_beta: 0.01
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]
mini-d4rl/halfcheetah/medium-v0:
  <<: *rebrac-defaults
  actor_beta: 0.001
  critic_beta: 0.01
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *rebrac-defaults
  actor_beta: 0.01
  critic_beta: 0.001
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *rebrac-defaults
  actor_beta: 0.01
  critic_beta: 0.1
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports): the default betas (not measured here) ===
D4RL/pen/human-v2:
  <<: *rebrac-defaults
D4RL/pen/cloned-v2:
  <<: *rebrac-defaults
D4RL/hammer/human-v2:
  <<: *rebrac-defaults
D4RL/hammer/cloned-v2:
  <<: *rebrac-defaults
D4RL/door/human-v2:
  <<: *rebrac-defaults
D4RL/door/cloned-v2:
  <<: *rebrac-defaults
D4RL/relocate/human-v2:
  <<: *rebrac-defaults
D4RL/relocate/cloned-v2:
  <<: *rebrac-defaults

# === The embedded default: uniform-random Pendulum-v1 ===
sb3-rlad/pendulum/random-v0:
  <<: *rebrac-defaults
  n_timesteps: 20000
