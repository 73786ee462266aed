actor_learning_rate: 3.0e-05
backup_entropy: false
batch_size: 256
bc_steps: 0
compile_update: auto
cql_alpha: 10.0
cql_n_actions: 10
dataset: mini-d4rl/walker2d/medium-v0
dataset_kwargs:
  normalize_observations: true
divergence_check_interval: 100
ent_coef: auto
fused_optimizers: true
gamma: 0.99
lagrange_threshold: null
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
