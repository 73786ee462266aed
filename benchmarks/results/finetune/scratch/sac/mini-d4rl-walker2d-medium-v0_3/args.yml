algo: sac
conf_file: null
dataset: null
detector: null
detector_epochs: null
device: auto
env: mini-d4rl/walker2d/medium-v0
eval_episodes: 10
eval_freq: 2500
finetune_steps: 30000
hyperparams:
  finetune_kwargs:
    offline_fraction: 0.0
log_folder: /work/main/benchmarks/results/finetune/scratch
log_interval: 1000
n_timesteps: 1
num_threads: 1
progress: false
save_freq: 10000
seed: 2
tensorboard_log: null
trained_agent: ''
trust_files: false
verbose: 1
