actor_penalty: null
actor_penalty_floor: null
actor_weighting: next
batch_size: 256
calibration: auto
compile_update: auto
dataset:
- mini-d4rl/hopper/medium-v0
- mini-d4rl/hopper/expert-v0
dataset_kwargs: {}
detector: null
detector_best_episodes: null
detector_fit_kwargs: null
detector_kwargs: null
divergence_check_interval: 100
ent_coef: null
fused_optimizers: true
gamma: 0.99
learning_rate: 0.0003
max_abs_q: 1000000.0
n_timesteps: 30000
normalize_observations: null
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 256
  - 256
seed: 0
setting: recommended
target_entropy: auto
target_penalty: 0.0
target_penalty_clip: 10.0
target_update_interval: 1
tau: 0.005
use_sde: false
w_max: 1.0
weight_fn: null
