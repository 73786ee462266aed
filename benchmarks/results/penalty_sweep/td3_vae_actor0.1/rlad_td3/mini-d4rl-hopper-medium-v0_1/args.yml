algo: rlad_td3
conf_file: null
dataset: null
detector: null
detector_epochs: null
device: auto
env: mini-d4rl/hopper/medium-v0
eval_episodes: 10
eval_freq: 5000
hyperparams:
  detector: vae
  detector_kwargs:
    atanh_actions: true
    n_samples: 1
  weight_fn: none
  actor_penalty: 0.1
log_folder: /work/main/benchmarks/results/penalty_sweep/td3_vae_actor0.1
log_interval: 1000
n_timesteps: 30000
num_threads: 1
progress: false
save_freq: 100000
seed: 0
tensorboard_log: null
trained_agent: ''
verbose: 1
