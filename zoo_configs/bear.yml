# bear: BEAR, for python -m sb3_rlad.train / benchmark.
# Format: RL Zoo's, one entry per dataset id and 'default' for the others; an entry is used whole.
# Keys: BEAR's arguments, n_timesteps (gradient steps), dataset (Minari ids), dataset_kwargs (buffer transforms).
# Sources:
# - BEAR's values: d3rlpy's reproductions/offline/bear.py (commit 38c34b6), BEARConfig's defaults for the rest.
# - The same values: the authors' rail-berkeley/d4rl_evaluations (bear/examples/bear_hdf5_d4rl.py).
# - Learning rates: actor 1e-4, critic 3e-4, VAE 3e-4, Lagrange multiplier 1e-3 from lagrange_init 1.0 (d3rlpy).
# - VAE 750x750 with KL weight 0.5, 256x256 actor, 2 critics, ensemble_lambda 0.75, 10 target samples (d3rlpy).
# - MMD: 4 samples, threshold 0.05, sigma 20, Laplacian kernel (Gaussian on halfcheetah) (d3rlpy).
# - 40,000 warm-start steps, 100 evaluation samples, ent_coef 0 (no entropy term), batch 256 (d3rlpy).
# - gamma 0.99, tau 0.005: d3rlpy's; n_timesteps 1M: CORL's D4RL protocol (d3rlpy's script runs 500k).
# - Pendulum entry: 20000 steps, learning rates 1e-3 as the other configs'; warm start 8% of the run as d3rlpy's.
# No per-dataset search: an entry differs from 'default' only in its dataset and kernel.

default: &bear-defaults
  # --finetune-steps N: half of each batch from the dataset (RLPD's symmetric sampling), one update per step
  finetune_kwargs: "dict(offline_fraction=0.5, learning_starts=0, train_freq=1, gradient_steps=1)"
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

# === The paper's 9 D4RL MuJoCo tasks, as local D4RL-protocol datasets (python -m sb3_rlad.datasets) ===
# medium-expert is D4RL's concatenation of medium and expert, so it is loaded as the two datasets.
mini-d4rl/hopper/medium-v0:
  <<: *bear-defaults
mini-d4rl/hopper/medium-replay-v0:
  <<: *bear-defaults
mini-d4rl/hopper/medium-expert-v0:
  <<: *bear-defaults
  dataset: [mini-d4rl/hopper/medium-v0, mini-d4rl/hopper/expert-v0]

mini-d4rl/walker2d/medium-v0:
  <<: *bear-defaults
mini-d4rl/walker2d/medium-replay-v0:
  <<: *bear-defaults
mini-d4rl/walker2d/medium-expert-v0:
  <<: *bear-defaults
  dataset: [mini-d4rl/walker2d/medium-v0, mini-d4rl/walker2d/expert-v0]

mini-d4rl/halfcheetah/medium-v0:
  <<: *bear-defaults
  mmd_kernel: gaussian
mini-d4rl/halfcheetah/medium-replay-v0:
  <<: *bear-defaults
  mmd_kernel: gaussian
mini-d4rl/halfcheetah/medium-expert-v0:
  <<: *bear-defaults
  mmd_kernel: gaussian
  dataset: [mini-d4rl/halfcheetah/medium-v0, mini-d4rl/halfcheetah/expert-v0]

# === The paper's 8 Adroit tasks (Minari's D4RL ports: Gymnasium-Robotics AdroitHand*-v1, 200-step episodes) ===
D4RL/pen/human-v2:
  <<: *bear-defaults
D4RL/pen/cloned-v2:
  <<: *bear-defaults
D4RL/hammer/human-v2:
  <<: *bear-defaults
D4RL/hammer/cloned-v2:
  <<: *bear-defaults
D4RL/door/human-v2:
  <<: *bear-defaults
D4RL/door/cloned-v2:
  <<: *bear-defaults
D4RL/relocate/human-v2:
  <<: *bear-defaults
D4RL/relocate/cloned-v2:
  <<: *bear-defaults

# === The embedded default: uniform-random Pendulum-v1 (the paper's section 5.2) ===
sb3-rlad/pendulum/random-v0:
  <<: *bear-defaults
  n_timesteps: 20000
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  warmup_steps: 1600
