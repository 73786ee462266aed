# The settings of benchmarks/penalty_sweep.py, in the order it runs them: each a zoo algorithm (algo) and its
# -params overrides (params, key: value, each value a quoted string passed as it is: key:value).
# The parts that settings share are anchors under "shared"; a setting merges one with <<: and overrides or adds keys.

shared:
  # The score is ActionDensity's on atanh(a) unless a setting names another detector; no loss weights
  density: &density
    detector: "action_density"
    detector_kwargs: "dict(atanh_actions=True)"
    weight_fn: "none"
  # The density as an actor penalty only (the TD3 and CQL settings; CQL keeps its zoo default's standardization)
  actor-penalty: &actor-penalty
    <<: *density
    actor_penalty: "0.1"
    target_penalty: "0"
  # The actor penalty with a fixed entropy coefficient (the SAC settings)
  sac-penalty: &sac-penalty
    <<: *actor-penalty
    ent_coef: "0.05"
  # The recommended setting of the entries other than hopper: observations standardized (TD3+BC's transform)
  recommended: &recommended
    <<: *sac-penalty
    dataset_kwargs: "dict(normalize_observations=True)"
  # The recommended setting of the hopper entries, which the settings below it vary one value at a time
  hopper-recommended: &hopper-recommended
    <<: *recommended
    actor_penalty: "1"
  # ReBRAC's recipe around the RLAD terms: LayerNorm critics, 3x256 networks, batch 1024, learning rate 1e-3
  rebrac-recipe: &rebrac-recipe
    policy: "LayerNormMlpPolicy"
    policy_kwargs: "dict(net_arch=[256, 256, 256])"
    batch_size: "1024"
    learning_rate: "0.001"

settings:
  sac_actor0.1_ent0.05:
    algo: rlad_sac
    params: *sac-penalty
  sac_actor0.3_ent0.05:
    algo: rlad_sac
    params:
      <<: *sac-penalty
      actor_penalty: "0.3"
  sac_actor1_ent0.05:
    algo: rlad_sac
    params:
      <<: *sac-penalty
      actor_penalty: "1"
  sac_actor0.1_ent0.05_normalized:
    algo: rlad_sac
    params: *recommended
  sac_actor0.3_ent0.05_normalized:
    algo: rlad_sac
    params:
      <<: *recommended
      actor_penalty: "0.3"
  sac_actor1_ent0.05_normalized:
    algo: rlad_sac
    params: *hopper-recommended
  sac_actor3_ent0.05_normalized:
    algo: rlad_sac
    params:
      <<: *recommended
      actor_penalty: "3"
  # A longer horizon: hopper-medium-expert's two behaviours are within 8% in discounted return at gamma = 0.99
  sac_actor1_ent0.05_normalized_gamma0.995:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      gamma: "0.995"
  # A min over ten critics (SAC-N's pessimism) where the data covers states thinly
  sac_actor1_ent0.05_normalized_critics10:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      policy_kwargs: "dict(net_arch=[256, 256], n_critics=10)"
  sac_actor0.1_ent0.05_normalized_critics10:
    algo: rlad_sac
    params:
      <<: *recommended
      policy_kwargs: "dict(net_arch=[256, 256], n_critics=10)"
  # Four times the batch: a steadier actor gradient between evaluations
  sac_actor1_ent0.05_normalized_batch1024:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      batch_size: "1024"
  # rl-zoo's linear learning-rate decay to 0 over the run: calmer late updates where the last score swings
  sac_actor1_ent0.05_normalized_lin:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      learning_rate: "lin_3e-4"
  sac_actor0.1_ent0.05_normalized_lin:
    algo: rlad_sac
    params:
      <<: *recommended
      learning_rate: "lin_3e-4"
  # A single-Gaussian behaviour density (its mode: the data's mean action, what BC fits) in place of the mixture
  sac_actor1_ent0.05_normalized_unimodal:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      detector_kwargs: "dict(atanh_actions=True, n_components=1)"
  sac_actor0.1_ent0.05_normalized_unimodal:
    algo: rlad_sac
    params:
      <<: *recommended
      detector_kwargs: "dict(atanh_actions=True, n_components=1)"
  # The density of the best half of the episodes by return: the pull towards the better behaviour of a mixture
  sac_actor1_ent0.05_normalized_best0.5:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      detector_best_episodes: "0.5"
  sac_actor0.1_ent0.05_normalized_best0.5:
    algo: rlad_sac
    params:
      <<: *recommended
      detector_best_episodes: "0.5"
  # A smaller fixed entropy coefficient: alpha log pi enters every bootstrapped value
  sac_actor0.1_ent0.01_normalized:
    algo: rlad_sac
    params:
      <<: *recommended
      ent_coef: "0.01"
  # A strong pull to the behaviour density with little entropy in the targets
  sac_actor1_ent0.01_normalized:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      ent_coef: "0.01"
  # The strong pull with little entropy on the density of the best half of the episodes
  sac_actor1_ent0.01_normalized_best0.5:
    algo: rlad_sac
    params:
      <<: *hopper-recommended
      ent_coef: "0.01"
      detector_best_episodes: "0.5"
  # The density fitted until its validation likelihood stops improving (at most 100 epochs), not ~5,000 steps
  sac_actor0.1_ent0.05_normalized_fit100:
    algo: rlad_sac
    params:
      <<: *recommended
      detector_fit_kwargs: "dict(epochs=100)"
  sac_actor0.1_floor0_ent0.05_normalized:
    algo: rlad_sac
    params:
      <<: *density
      actor_penalty: "0.1"
      actor_penalty_floor: "0"
      target_penalty: "0"
      ent_coef: "0.05"
      dataset_kwargs: "dict(normalize_observations=True)"
  sac_actor0.1_target0.1_ent0.05_normalized:
    algo: rlad_sac
    params:
      <<: *recommended
      target_penalty: "0.1"
  sac_actor0.1_target0.1_ent0.05:
    algo: rlad_sac
    params:
      <<: *sac-penalty
      target_penalty: "0.1"
  sac_actor1_ent_auto:
    algo: rlad_sac
    params:
      <<: *sac-penalty
      actor_penalty: "1"
      ent_coef: "auto"
  sac_actor1_target0.3_ent0.05:
    algo: rlad_sac
    params:
      <<: *sac-penalty
      actor_penalty: "1"
      target_penalty: "0.3"
  # The recommended setting (the plain constructor's) on ReBRAC's recipe
  sac_rebrac_recipe:
    algo: rlad_sac
    params: *rebrac-recipe
  td3_rebrac_recipe:
    algo: rlad_td3
    params: *rebrac-recipe
  # The recommended setting on ReBRAC's recipe with the score inside the target too
  td3_rebrac_recipe_target0.1:
    algo: rlad_td3
    params:
      <<: *rebrac-recipe
      target_penalty: "0.1"
  # CQL's own entropy tuning kept
  cql_actor0.1:
    algo: rlad_cql
    params:
      <<: *actor-penalty
      compile_update: "True"
  # CQL's entropy coefficient fixed as on SAC (the learned one rose at its largest rate with the penalty on)
  cql_actor0.1_ent0.05:
    algo: rlad_cql
    params:
      <<: *actor-penalty
      ent_coef: "0.05"
      compile_update: "True"
  td3_actor0.03:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      actor_penalty: "0.03"
  td3_actor0.1:
    algo: rlad_td3
    params: *actor-penalty
  # The recommended setting's penalty and standardized observations on the deterministic host (no entropy term)
  td3_actor0.1_normalized:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      dataset_kwargs: "dict(normalize_observations=True)"
  td3_actor1_normalized:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      actor_penalty: "1"
      dataset_kwargs: "dict(normalize_observations=True)"
  td3_actor0.3:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      actor_penalty: "0.3"
  td3_actor1:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      actor_penalty: "1"
  td3_actor0.1_target0.03:
    algo: rlad_td3
    params:
      <<: *actor-penalty
      target_penalty: "0.03"
  td3_vae_actor0.1:
    algo: rlad_td3
    params:
      detector: "vae"
      detector_kwargs: "dict(atanh_actions=True, n_samples=1)"
      weight_fn: "none"
      actor_penalty: "0.1"
  td3_rnd_actor0.1:
    algo: rlad_td3
    params:
      detector: "rnd"
      detector_kwargs: "dict(atanh_actions=True)"
      weight_fn: "none"
      actor_penalty: "0.1"
