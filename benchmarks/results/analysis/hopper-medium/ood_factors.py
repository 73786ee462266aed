"""
One fit of the D_ood extractor on hopper-medium: the MC-dropout variances of 10,000 random-policy steps
against the threshold factor (writes ood_factors.json next to this file).

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/results/analysis/hopper-medium/ood_factors.py
"""

import json
from pathlib import Path

import numpy as np
import torch as th

from sb3_rlad.analysis import OODExtractor, random_policy_pairs
from sb3_rlad.analysis.qvalues import scale_actions
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer

FACTORS = (10, 3, 1, 0.5, 0.3, 0.1)

th.set_num_threads(1)
buffer = OfflineReplayBuffer.from_minari("mini-d4rl/hopper/medium-v0", device="cpu")
observations, actions = buffer.observations.numpy(), buffer.actions.numpy()
extractor = OODExtractor(seed=0).fit(observations, actions)
assert extractor.max_train_variance is not None
candidates = random_policy_pairs(buffer, 10_000, seed=0)
variances = extractor.variances(candidates.observations, scale_actions(candidates.actions, buffer.action_space))
largest = extractor.max_train_variance
report = {
    "max_train_variance": largest,
    "train_variance_quantiles_50_99_999": np.quantile(extractor.variances(observations, actions), [0.5, 0.99, 0.999]).tolist(),
    "candidate_variance_quantiles_10_50_90_99_max": np.quantile(variances, [0.1, 0.5, 0.9, 0.99, 1.0]).tolist(),
    "n_candidates": len(variances),
    "n_above": {str(factor): int((variances > factor * largest).sum()) for factor in FACTORS},
}
Path(__file__).with_name("ood_factors.json").write_text(json.dumps(report, indent=1) + "\n")
print(json.dumps(report, indent=1))
