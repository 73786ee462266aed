# crossq: OfflineCrossQ (plain CrossQ trained offline), for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: OfflineCrossQ's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - 1M steps, batch 256, gamma 0.99: CORL's D4RL protocol (the RLAD paper's).
# - Learning rate 1e-3: sb3-contrib's CrossQ default (the CrossQ paper's), as its policy_delay 3 and networks.
# - Pendulum entry: RL Zoo's Pendulum-v1 SAC values (hyperparams/sac.yml): 20000 steps, learning rate 1e-3.
# No per-dataset search: an entry differs from 'default' only in its dataset.

default: &crossq-defaults
  # --finetune-steps N: half of each batch from the dataset (RLPD's symmetric sampling), one update per step
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  batch_size: 256
  gamma: 0.99

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *crossq-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *crossq-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *crossq-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *crossq-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *crossq-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *crossq-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *crossq-defaults
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *crossq-defaults
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *crossq-defaults
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *crossq-defaults
D4RL/pen/cloned-v2:
  <<: *crossq-defaults
D4RL/hammer/human-v2:
  <<: *crossq-defaults
D4RL/hammer/cloned-v2:
  <<: *crossq-defaults
D4RL/door/human-v2:
  <<: *crossq-defaults
D4RL/door/cloned-v2:
  <<: *crossq-defaults
D4RL/relocate/human-v2:
  <<: *crossq-defaults
D4RL/relocate/cloned-v2:
  <<: *crossq-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *crossq-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
