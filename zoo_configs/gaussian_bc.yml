# gaussian_bc: GaussianBC (maximum-likelihood Gaussian behaviour cloning), for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: GaussianBC's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - Training values: bc.yml's (1M steps, batch 256, Adam 3e-4, 256x256 MLP, standardized observations).
# - The policy: IQL's (arXiv:2110.06169), a tanh mean and a learned state-independent log std in [-5, 2].
# - No gamma or tau: no critic.
# - Pendulum entry: 20000 steps and learning rate 1e-3, as td3.yml's.
# No per-dataset search: an entry differs from 'default' only in its dataset.

default: &gaussian-bc-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  batch_size: 256
  policy_kwargs: "dict(net_arch=[256, 256])"
  dataset_kwargs:
    normalize_observations: true

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *gaussian-bc-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *gaussian-bc-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *gaussian-bc-defaults
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *gaussian-bc-defaults
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *gaussian-bc-defaults
D4RL/pen/cloned-v2:
  <<: *gaussian-bc-defaults
D4RL/hammer/human-v2:
  <<: *gaussian-bc-defaults
D4RL/hammer/cloned-v2:
  <<: *gaussian-bc-defaults
D4RL/door/human-v2:
  <<: *gaussian-bc-defaults
D4RL/door/cloned-v2:
  <<: *gaussian-bc-defaults
D4RL/relocate/human-v2:
  <<: *gaussian-bc-defaults
D4RL/relocate/cloned-v2:
  <<: *gaussian-bc-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *gaussian-bc-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
