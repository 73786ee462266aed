batch_size: 256
compile_update: auto
dataset: mini-d4rl/halfcheetah/medium-v0
dataset_kwargs: {}
divergence_check_interval: 100
ent_coef: auto
finetune_kwargs:
  offline_fraction: 0.5
  learning_starts: 0
  train_freq: 1
  gradient_steps: 1
finetune_steps: 30000
fused_optimizers: true
gamma: 0.99
learning_rate: 0.0003
max_abs_q: 1000000.0
n_timesteps: 30000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 256
  - 256
seed: 2
target_entropy: auto
target_update_interval: 1
tau: 0.005
use_sde: false
