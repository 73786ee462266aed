actor_lr_schedule: cosine
batch_size: 256
beta: 3.0
compile_update: auto
dataset: mini-d4rl/hopper/expert-v0
dataset_kwargs: {}
divergence_check_interval: 100
expectile: 0.7
fused_optimizers: true
gamma: 0.99
learning_rate: 0.0003
max_abs_q: 1000000.0
max_weight: 100.0
n_timesteps: 30000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 256
  - 256
seed: 2
tau: 0.005
