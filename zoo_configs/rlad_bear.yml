# Hyperparameters of rlad_bear (RLADBEAR) for python -m sb3_rlad.train / sb3_rlad.benchmark (RL Zoo's format:
# one entry per dataset id, 'default' for the others; an entry is used whole, shared values are YAML anchors).
# Besides the constructor arguments of RLADBEAR: n_timesteps (gradient steps), dataset (Minari id(s) to load
# when they differ from the key; several are concatenated) and dataset_kwargs (OfflineReplayBuffer transforms).
#
# Where the values come from:
# - d3rlpy's D4RL MuJoCo reproduction (takuseno/d3rlpy reproductions/offline/bear.py, commit 38c34b6, with
#   BEARConfig's defaults for what it leaves out): actor learning rate 1e-4, critic 3e-4, VAE 3e-4 (750x750,
#   latent 2 x action_dim, KL weight 0.5), Lagrange multiplier learning rate 1e-3 from 1.0 (log clipped to
#   [-5, 10]), batch 256, 256x256 actor and 2 critics, lambda 0.75, 10 target samples, 4 MMD samples,
#   threshold 0.05, sigma 20, the Laplacian kernel (Gaussian for halfcheetah), 40,000 warm-start steps,
#   100 evaluation samples, no entropy term (its temperature is fixed at 1e-20: ent_coef 0), gamma 0.99,
#   tau 0.005. rail-berkeley/d4rl_evaluations (bear/examples/bear_hdf5_d4rl.py, rlkit/torch/sac/bear.py)
#   uses the same values.
# - RLAD: the score as an actor penalty (below).
# - n_timesteps: the project's D4RL protocol (CORL: 1M gradient steps; d3rlpy's script runs 500k).
# - Pendulum (the embedded random-policy dataset): untuned; 20000 steps and learning rate 1e-3 (actor and
#   critic) as the other configs' entry (RL Zoo's Pendulum-v1 SAC), warm start 8% of the run as d3rlpy's 40k of 500k.
# Untuned: no per-dataset search was run; an entry differs from 'default' only in its dataset and kernel.

default: &rlad-bear-defaults
  # Online fine-tuning (--finetune-steps N): batches half dataset, half new transitions, one update per
  # environment step from the first step; the penalties keep their strength
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1, penalty_decay_steps=0)"
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  vae_learning_rate: !!float 3e-4
  lagrange_learning_rate: !!float 1e-3
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  ent_coef: 0.0
  ensemble_lambda: 0.75
  n_target_samples: 10
  n_mmd_samples: 4
  mmd_kernel: laplacian
  mmd_sigma: 20.0
  mmd_threshold: 0.05
  lagrange_init: 1.0
  warmup_steps: 40000
  vae_kl_weight: 0.5
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=2, vae_net_arch=[750, 750], n_eval_samples=100)"
  # The RLAD terms: the class's defaults, the recommended setting (one rule for every dataset; docs: the RLAD page)

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *rlad-bear-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *rlad-bear-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *rlad-bear-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *rlad-bear-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *rlad-bear-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *rlad-bear-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *rlad-bear-defaults
  mmd_kernel: gaussian
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *rlad-bear-defaults
  mmd_kernel: gaussian
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *rlad-bear-defaults
  mmd_kernel: gaussian
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *rlad-bear-defaults
D4RL/pen/cloned-v2:
  <<: *rlad-bear-defaults
D4RL/hammer/human-v2:
  <<: *rlad-bear-defaults
D4RL/hammer/cloned-v2:
  <<: *rlad-bear-defaults
D4RL/door/human-v2:
  <<: *rlad-bear-defaults
D4RL/door/cloned-v2:
  <<: *rlad-bear-defaults
D4RL/relocate/human-v2:
  <<: *rlad-bear-defaults
D4RL/relocate/cloned-v2:
  <<: *rlad-bear-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *rlad-bear-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  warmup_steps: 1600
