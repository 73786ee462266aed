# Search spaces of python -m sb3_rlad.train --optimize, one entry per algorithm (its --algo name).
# A hyperparameter's range: {low, high} (integers: an integer range; log: true for a log scale) or {choices: [...]}.
# A sampled value replaces the zoo entry's; the other hyperparameters keep the zoo entry's values.

# The RLAD terms, shared by every RLAD class
rlad-terms: &rlad-terms
  actor_penalty: {low: 0.01, high: 3.0, log: true}
  target_penalty: {choices: [0.0, 0.1, 0.3]}
  detector_best_episodes: {choices: [0.25, 0.5, 1.0]}
# A SAC-based host: learning rate, batch and a fixed entropy coefficient
soft-host: &soft-host
  learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
  batch_size: {choices: [256, 512, 1024]}
  ent_coef: {low: 0.001, high: 0.2, log: true}
# A TD3-based host: learning rate and batch
deterministic-host: &deterministic-host
  learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
  batch_size: {choices: [256, 512, 1024]}

rlad_sac: {<<: [*soft-host, *rlad-terms]}
rlad_sac_paper: {<<: *soft-host, w_max: {low: 0.5, high: 10.0, log: true}}
sac_rnd: {<<: [*soft-host, *rlad-terms]}
rlad_tqc: {<<: [*soft-host, *rlad-terms]}
rlad_crossq: {<<: [*soft-host, *rlad-terms]}
rlad_cql: {<<: [*soft-host, *rlad-terms], cql_alpha: {low: 0.5, high: 10.0, log: true}}
rlad_bear: {<<: [*deterministic-host, *rlad-terms]}
rlad_td3: {<<: [*deterministic-host, *rlad-terms]}
spot: {<<: [*deterministic-host, *rlad-terms]}
sac: *soft-host
td3: *deterministic-host
td3_bc: {<<: *deterministic-host, alpha: {low: 0.5, high: 10.0, log: true}}
rebrac:
  <<: *deterministic-host
  actor_beta: {low: 0.001, high: 1.0, log: true}
  critic_beta: {low: 0.001, high: 1.0, log: true}
bc: *deterministic-host
gaussian_bc: *deterministic-host
iql:
  <<: *deterministic-host
  expectile: {low: 0.5, high: 0.95}
  beta: {low: 0.5, high: 10.0, log: true}
cql: {<<: *soft-host, cql_alpha: {low: 0.5, high: 10.0, log: true}}
bear: {<<: *deterministic-host, mmd_threshold: {low: 0.01, high: 0.2, log: true}}
