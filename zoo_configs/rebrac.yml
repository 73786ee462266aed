# rebrac: ReBRAC, for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: ReBRAC's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - ReBRAC (arXiv:2305.09836) as CORL's algorithms/offline/rebrac.py: 1M steps, Adam 1e-3, batch 1024, 3x256 MLPs.
# - Also CORL's: LayerNorm critic, gamma 0.99, tau 0.005, policy_delay 2, target noise 0.2 clipped at 0.5.
# - Also CORL's: the actor loss's Q term normalized by its batch mean |Q| (normalize_q).
# - actor_beta, critic_beta of the MuJoCo entries: the paper's, CORL's configs/offline/rebrac/<env>/<dataset>_v2.yaml.
# - 'default' betas (0.01, 0.01): the median of the paper's MuJoCo values.
# - Observations standardized with the dataset's mean and std: d3rlpy's ReBRAC reproduction.
# - Pendulum entry: 20000 steps, as td3.yml's.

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

# === The paper's 8 Adroit tasks (Minari's D4RL ports): the 'default' betas ===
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
