"""
Command line of the anomaly detectors.

    python -m sb3_rlad.detectors fit --dataset mini-d4rl/hopper/medium-v0 --detector deep_svdd -o hopper_svdd.pt \\
        [--epochs N] [--batch-size N] [--lr LR] [--seed 0] [--holdout 0.1] [--param rep_dim:16 ...] [--progress-bar]
    python -m sb3_rlad.detectors evaluate --detector hopper_svdd.pt --dataset mini-d4rl/hopper/medium-v0 \\
        [--other-dataset mini-d4rl/hopper/expert-v0] [--noise-std 0.3] [--seed 0]
"""

import argparse
import sys
import time
from collections.abc import Sequence

from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.overrides import StoreDict
from sb3_rlad.detectors import BaseDetector, DetectorFileError, PyODDetector, load_detector, make_detector
from sb3_rlad.detectors.evaluation import detection_auroc
from sb3_rlad.detectors.registry import DETECTOR_REGISTRY

ANOMALY_LABELS = {
    "random": "(a) uniform random actions",
    "noisy": "(b) actions + N(0, {noise_std}^2) noise",
    "other": "(c) pairs of {other}",
}


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the command line.

    :param argv: Arguments without the program name (default: ``sys.argv[1:]``)
    :return: Exit status: 0 on success, 2 on bad input
    """
    args = _parser().parse_args(argv)
    try:
        if args.command == "fit":
            _fit(args)
        else:
            _evaluate(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.detectors", description="Fit and evaluate anomaly detectors.")
    commands = parser.add_subparsers(dest="command", required=True)
    fit = commands.add_parser("fit", help="fit a detector on a dataset's (observation, action) pairs and save it")
    fit.add_argument("--dataset", required=True, help="Minari dataset id")
    # A PyOD detector needs a model object and cannot be saved: not for the command line
    saveable = sorted(name for name, cls in DETECTOR_REGISTRY.items() if not issubclass(cls, PyODDetector))
    fit.add_argument("--detector", required=True, choices=saveable, help="detector to fit")
    fit.add_argument("-o", "--output", required=True, help="the .pt file to write")
    fit.add_argument("--epochs", type=int, help="epochs per training phase (default: the detector's step budget)")
    fit.add_argument("--batch-size", type=int, help="mini-batch size (default 1024)")
    fit.add_argument("--lr", type=float, help="Adam learning rate (default: Deep SVDD 3e-4, DAGMM 1e-3)")
    fit.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    fit.add_argument("--device", default="auto", help="torch device (default: cuda if available)")
    fit.add_argument(
        "--holdout",
        type=float,
        default=0.1,
        help="fraction of the dataset's last transitions left out for evaluate (default 0.1)",
    )
    fit.add_argument(
        "--param",
        nargs="+",
        action=StoreDict,
        default={},
        metavar="KEY:VALUE",
        help='detector hyperparameters, as the train CLI\'s -params (hidden_sizes:"(64, 64)" action_features:residual)',
    )
    fit.add_argument("--progress-bar", action="store_true", help="show a progress bar")
    evaluate = commands.add_parser("evaluate", help="print the detection AUROC table of a saved detector")
    evaluate.add_argument("--detector", required=True, help="the detector's .pt file")
    evaluate.add_argument("--dataset", required=True, help="Minari dataset id of the normal pairs")
    evaluate.add_argument("--other-dataset", help="Minari dataset id of another dataset of the same env, for (c)")
    evaluate.add_argument("--noise-std", type=float, default=0.3, help="action noise of (b) (default 0.3)")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the synthetic anomalies (default 0)")
    evaluate.add_argument("--device", default="auto", help="torch device (default: cuda if available)")
    return parser


def _fit(args: argparse.Namespace) -> None:
    if not 0.0 <= args.holdout < 1.0:
        raise ValueError(f"--holdout must be in [0, 1), got {args.holdout}")
    buffer = OfflineReplayBuffer.from_minari(args.dataset, device="cpu")
    n_fit = buffer.size() - int(buffer.size() * args.holdout)
    detector = make_detector(args.detector, **args.param)
    start = time.perf_counter()
    detector.fit(
        (buffer.observations[:n_fit], buffer.actions[:n_fit]),
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        device=args.device,
        progress_bar=args.progress_bar,
    )
    # Fitted on the dataset's first rows, not on the buffer itself
    detector.dataset_name = buffer.dataset_name
    detector.fit_metadata.update(dataset=args.dataset, holdout_start=n_fit)
    detector.save(args.output)
    print(
        f"Fitted {args.detector} on {n_fit:,} of {buffer.size():,} pairs of {args.dataset} "
        f"in {time.perf_counter() - start:.1f} s; wrote {args.output}"
    )


def _evaluate(args: argparse.Namespace) -> None:
    buffer = OfflineReplayBuffer.from_minari(args.dataset, device="cpu")
    input_dim = buffer.observations.shape[1] + buffer.actions.shape[1]
    try:
        detector = load_detector(args.detector, device=args.device, input_dim=input_dim)
    except DetectorFileError as error:
        raise ValueError(str(error)) from error
    start, description = _evaluation_range(detector, args.dataset, buffer.size())
    other = None
    if args.other_dataset is not None:
        other_buffer = OfflineReplayBuffer.from_minari(args.other_dataset, device="cpu")
        other = (other_buffer.observations, other_buffer.actions)
    aurocs = detection_auroc(
        detector,
        buffer.observations[start:],
        buffer.actions[start:],
        other=other,
        noise_std=args.noise_std,
        seed=args.seed,
    )
    print(f"{type(detector).__name__} from {args.detector}, normal pairs: {description}")
    print(f"{'anomalies':<48} AUROC")
    for kind, auroc in aurocs.items():
        label = ANOMALY_LABELS[kind].format(noise_std=args.noise_std, other=args.other_dataset)
        print(f"{label:<48} {auroc:.3f}")


def _evaluation_range(detector: BaseDetector, dataset: str, size: int) -> tuple[int, str]:
    """First row of the pairs to evaluate on: the held-out rows if the detector was fitted on this dataset."""
    if detector.fit_metadata.get("dataset") == dataset and "holdout_start" in detector.fit_metadata:
        start = int(detector.fit_metadata["holdout_start"])
        if start < size:
            return start, f"the {size - start:,} held-out pairs of {dataset}"
        return 0, f"all {size:,} pairs of {dataset} (the detector was fitted on all of them, none held out)"
    return 0, f"all {size:,} pairs of {dataset}"


if __name__ == "__main__":
    sys.exit(main())
