algo: rlad_sac
conf_file: null
dataset: null
detector: null
detector_epochs: null
device: auto
env: mini-d4rl/hopper/medium-replay-v0
eval_episodes: 10
eval_freq: 5000
finetune_steps: 0
hyperparams:
  detector: action_density
  detector_kwargs:
    atanh_actions: true
  weight_fn: none
  actor_penalty: 1
  target_penalty: 0
  ent_coef: 0.01
  dataset_kwargs:
    normalize_observations: true
  detector_best_episodes: 0.5
log_folder: /work/main/benchmarks/results/penalty_sweep/sac_actor1_ent0.01_normalized_best0.5
log_interval: 1000
n_timesteps: 30000
num_threads: 1
progress: false
save_freq: 100000
seed: 0
tensorboard_log: null
trained_agent: ''
trust_files: false
verbose: 1
