# Hyperparameters of gaussian_bc (GaussianBC, Gaussian maximum-likelihood behaviour cloning) for
# python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format: one entry per dataset id, 'default' for the
# others; an entry is used whole, shared values are YAML anchors). Besides the constructor arguments of
# GaussianBC: n_timesteps (gradient steps), dataset (Minari id(s) to load when they differ from the key;
# several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - The training settings of bc.yml (the BC baseline of TD3+BC, arXiv:2106.06860, and CORL): 1M gradient
#   steps, batch 256, Adam learning rate 3e-4, 256x256 MLP, observations normalized with the dataset's mean
#   and std (dataset_kwargs normalize_observations). No critic: no gamma, tau.
# - The policy is IQL's (Kostrikov et al. 2021, arXiv:2110.06169, and its authors' code): a tanh mean and a
#   learned state-independent log std, initialised at 0 and clamped to [-5, 2] (GaussianPolicy's defaults).
# - Pendulum (the embedded random-policy dataset): 20000 steps and learning rate 1e-3 as td3.yml's entry.
# Untuned: no per-dataset search was run; an entry differs from 'default' only in its dataset.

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
