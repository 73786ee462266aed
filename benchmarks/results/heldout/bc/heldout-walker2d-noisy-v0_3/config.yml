batch_size: 256
compile_update: auto
dataset: heldout/walker2d/noisy-v0
dataset_kwargs:
  normalize_observations: true
divergence_check_interval: 100
fused_optimizers: true
learning_rate: 0.0003
max_abs_q: 1000000.0
n_timesteps: 30000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 256
  - 256
seed: 2
