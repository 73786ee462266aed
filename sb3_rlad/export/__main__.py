"""
Export a trained run's deterministic policy as a standalone graph:
``python -m sb3_rlad.export -f logs/ --algo rlad_sac --env mini-d4rl/hopper/medium-v0 --format onnx -o policy.onnx``.

Finds the run's model as ``python -m sb3_rlad.evaluate`` does (the latest finished run or ``--exp-id``; its
final model, its best or a checkpoint) and writes its policy with ``export_policy``: the environment's raw
observation in, the action in the environment's units out.
"""

import argparse
from collections.abc import Sequence
from pathlib import Path

from sb3_rlad.common.names import ALGORITHM_CLASSES, PENDULUM_DATASET_ID, normalized_dataset_id
from sb3_rlad.common.overrides import add_model_arguments
from sb3_rlad.export.formats import FORMATS, check_format


def make_parser() -> argparse.ArgumentParser:
    """:return: The parser of ``python -m sb3_rlad.export``"""
    parser = argparse.ArgumentParser(prog="python -m sb3_rlad.export", description=__doc__)
    add_model_arguments(parser, "Export", ALGORITHM_CLASSES, PENDULUM_DATASET_ID)
    parser.add_argument(
        "--format", default="onnx", metavar="{" + ",".join(FORMATS) + "}", help="Format of the graph (default: onnx)"
    )
    parser.add_argument("-o", "--output", required=True, type=Path, help="File to write")
    parser.add_argument(
        "--trust-files", action="store_true",
        help="Unpickle the model zip as SB3 does, which runs any code it holds (only for files you trust)",
    )  # fmt: skip
    return parser


def main(argv: Sequence[str] | None = None) -> Path:
    """
    :param argv: Command-line arguments (default: ``sys.argv[1:]``)
    :return: The file written
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        check_format(args.format)
    except (ValueError, ImportError) as error:
        parser.exit(2, f"{parser.prog}: error: --format: {error}\n")
    if args.output.is_dir():
        parser.exit(2, f"{parser.prog}: error: -o/--output {args.output} is a folder, not a file to write\n")
    # Imported once the arguments are checked: --help and a bad flag answer without loading torch
    from sb3_rlad.evaluate import model_path, run_folder
    from sb3_rlad.export.graph import export_policy
    from sb3_rlad.zoo.experiment import load_algorithm

    try:
        env_key = normalized_dataset_id(args.env)
        path = model_path(run_folder(Path(args.folder), args.algo, env_key, args.exp_id), env_key, args.load_best,
                          args.load_checkpoint)  # fmt: skip
        model = load_algorithm(args.algo, path, device="cpu", trusted=args.trust_files)
        output = export_policy(model, args.output, args.format)
    except (ValueError, FileNotFoundError) as error:
        parser.exit(2, f"{parser.prog}: error: {error}\n")
    print(f"Exported the deterministic policy of {path} to {output} ({args.format})")
    return output


if __name__ == "__main__":
    main()
