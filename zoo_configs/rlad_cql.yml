# Hyperparameters of rlad_cql (RLADCQL) for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format:
# one entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of RLADCQL: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - CORL (Tarasov et al. 2022), configs/offline/cql/<env>/<dataset>_v2.yaml for the D4RL MuJoCo tasks:
#   1M gradient steps, batch 256, cql_alpha 10, 10 sampled actions (uniform, pi(s), pi(s')) with importance
#   sampling, no max-backup, no entropy in the backup, no behaviour-cloning warm start (bc_steps 0), critic
#   learning rate 3e-4, actor and entropy-coefficient learning rate 3e-5, automatic entropy tuning with target
#   entropy -action_dim, gamma 0.99, tau 0.005, observations normalized with the dataset's mean and std
#   (dataset_kwargs normalize_observations). CORL's hopper-medium config alone also rescales rewards; not here.
# - CORL's Adroit configs (pen/hammer/door/relocate human and cloned): the Lagrange variant,
#   cql_alpha 1 and target gap (lagrange_threshold) 5.
# - Networks: 256x256 MLPs (CORL and the authors use three hidden layers of 256; the other algorithms here use two).
# - Pendulum (the embedded random-policy dataset): 20000 steps and learning rates 1e-3 as sac.yml's entry
#   (RL Zoo's tuned Pendulum-v1 values for SAC).
# - RLAD: the recommended setting of rlad_sac.yml (below); the conservative term is never weighted or penalized.
# Untuned: no per-dataset search was run; an entry differs from 'default' only in its dataset and in the
# Adroit entries' Lagrange settings.

default: &rlad-cql-defaults
  # Online fine-tuning (--finetune-steps N): batches half dataset, half new transitions, one update per
  # environment step from the first step; the penalties keep their strength
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1, penalty_decay_steps=0)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  cql_alpha: 10.0
  cql_n_actions: 10
  backup_entropy: false
  bc_steps: 0
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 3e-5
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  policy_kwargs: "dict(net_arch=[256, 256])"
  dataset_kwargs:
    normalize_observations: true
  # The RLAD terms: the class's defaults, the recommended setting (one rule for every dataset; docs: the RLAD page)

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *rlad-cql-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *rlad-cql-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *rlad-cql-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *rlad-cql-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *rlad-cql-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *rlad-cql-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *rlad-cql-defaults
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *rlad-cql-defaults
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *rlad-cql-defaults
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
# CORL's Adroit settings: the Lagrange variant with cql_alpha 1 and target gap 5.
D4RL/pen/human-v2: &rlad-cql-adroit
  <<: *rlad-cql-defaults
  cql_alpha: 1.0
  lagrange_threshold: 5.0
D4RL/pen/cloned-v2:
  <<: *rlad-cql-adroit
D4RL/hammer/human-v2:
  <<: *rlad-cql-adroit
D4RL/hammer/cloned-v2:
  <<: *rlad-cql-adroit
D4RL/door/human-v2:
  <<: *rlad-cql-adroit
D4RL/door/cloned-v2:
  <<: *rlad-cql-adroit
D4RL/relocate/human-v2:
  <<: *rlad-cql-adroit
D4RL/relocate/cloned-v2:
  <<: *rlad-cql-adroit

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *rlad-cql-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
