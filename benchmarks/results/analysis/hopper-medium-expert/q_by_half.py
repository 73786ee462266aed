"""
Why the recommended RLAD setting collapses on hopper-medium-expert: Q-values, the policy's distance to the data's
actions and its standardized score on the medium and the expert half of the dataset, for the score table's seed-0
run (its best model, at 5,000 steps, and its final one).

Usage::

    MINARI_DATASETS_PATH=/path/to/datasets python benchmarks/results/analysis/hopper-medium-expert/q_by_half.py

Writes ``q_by_half.md`` beside this file.
"""

from pathlib import Path

import torch as th

from sb3_rlad import RLADSAC, OfflineReplayBuffer
from sb3_rlad.common.files import write_text

RUN = Path(__file__).parents[3] / "results" / "grid" / "rlad_sac" / "mini-d4rl-hopper-medium-expert-v0_1"
HALVES = ("mini-d4rl/hopper/medium-v0", "mini-d4rl/hopper/expert-v0")


def main() -> None:
    th.set_num_threads(1)
    buffer = OfflineReplayBuffer.from_minari(list(HALVES), device="cpu")
    n_medium = OfflineReplayBuffer.from_minari(HALVES[0], device="cpu").buffer_size
    lines = [
        "| model | half | Q(s, a_data) | Q(s, pi(s)) | z(s, pi(s)) | mean abs(pi(s) - a_data) |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("best_model", "mini-d4rl-hopper-medium-expert-v0"):
        model = RLADSAC.load(RUN / name, dataset=buffer, device="cpu", trusted=True)  # the project's own run
        assert model.detector is not None
        with th.no_grad():
            observations, actions = buffer.observations, buffer.actions
            policy_actions = model.actor(observations, deterministic=True)
            q_data = th.cat(model.critic(observations, actions), dim=1).min(dim=1).values
            q_policy = th.cat(model.critic(observations, policy_actions), dim=1).min(dim=1).values
            z_policy = model.standardized_scores(model.detector.score(observations, policy_actions))
        for half, rows in (("medium", slice(0, n_medium)), ("expert", slice(n_medium, None))):
            distance = (policy_actions[rows] - actions[rows]).abs().mean()
            lines.append(f"| {name} | {half} | {q_data[rows].mean():.1f} | {q_policy[rows].mean():.1f} | "
                         f"{z_policy[rows].mean():.2f} | {distance:.3f} |")  # fmt: skip
    write_text(Path(__file__).with_name("q_by_half.md"), "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
