actor_penalty: 1
actor_penalty_floor: null
actor_weighting: next
batch_size: 256
calibration: auto
compile_update: auto
dataset: mini-d4rl/walker2d/medium-replay-v0
dataset_kwargs:
  normalize_observations: true
detector: action_density
detector_best_episodes: 0.5
detector_fit_kwargs: null
detector_kwargs:
  atanh_actions: true
divergence_check_interval: 100
ent_coef: 0.01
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
seed: 0
target_entropy: auto
target_penalty: 0
target_penalty_clip: 10.0
target_update_interval: 1
tau: 0.005
use_sde: false
w_max: 1.0
weight_fn: none
