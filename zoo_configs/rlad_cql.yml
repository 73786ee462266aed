# rlad_cql: RLADCQL (CQL with the RLAD terms), for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: RLADCQL's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - CORL's configs/offline/cql/<env>/<dataset>_v2.yaml (D4RL MuJoCo): 1M steps, batch 256, cql_alpha 10.
# - Also CORL's: 10 sampled actions, no entropy in the backup, bc_steps 0 (no BC warm start), gamma 0.99, tau 0.005.
# - Also CORL's: critic learning rate 3e-4, actor and entropy learning rate 3e-5, standardized observations.
# - Raw rewards (CORL's hopper-medium config alone rescales them).
# - Adroit entries: CORL's Adroit configs, the Lagrange variant, cql_alpha 1, target gap (lagrange_threshold) 5.
# - Networks 256x256, as the other algorithms here (CORL and the CQL authors use 3x256).
# - Pendulum entry: 20000 steps and learning rates 1e-3, as sac.yml's (RL Zoo's Pendulum-v1 SAC).
# - RLAD terms: RLADCQL's defaults, the recommended setting; the conservative term is never weighted.
# No per-dataset search: an entry differs from its domain's entry only in its dataset.

default: &rlad-cql-defaults
  # --finetune-steps N: half of each batch from the dataset (RLPD's), one update per step, penalties kept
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
  # The RLAD terms: the class's defaults, the recommended setting (sb3_rlad.rlad.setting)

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
