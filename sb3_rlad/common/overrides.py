"""
``key:value`` overrides of the command-line tools, parsed from Python literal syntax without ``eval``: literals,
``dict(key=literal, ...)`` and dotted names (``nn.ReLU``, kept as strings) only; and their ``--num-threads``.
"""

import argparse
import ast
from collections.abc import Iterable, Sequence
from typing import Any


class ConfigError(ValueError):
    """A hyperparameter file, entry, key or value that cannot be used."""


def _literal(node: ast.AST, text: str) -> Any:
    """
    :param node: A parsed expression
    :param text: The whole value, for the error message
    :return: The value of a literal, ``dict(...)`` call or dotted name (as a string)
    """
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd) and isinstance(node.operand, ast.Constant):
        value = _literal(node.operand, text)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [_literal(element, text) for element in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_literal(element, text) for element in node.elts)
    if isinstance(node, ast.Dict) and all(key is not None for key in node.keys):
        return {_literal(key, text): _literal(value, text) for key, value in zip(node.keys, node.values, strict=True)}  # type: ignore[arg-type]
    is_dict_call = isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
    if is_dict_call and not node.args and all(keyword.arg is not None for keyword in node.keywords):  # type: ignore[attr-defined]
        return {keyword.arg: _literal(keyword.value, text) for keyword in node.keywords}  # type: ignore[attr-defined]
    if isinstance(node, ast.Name | ast.Attribute) and _dotted_name(node) is not None:
        return _dotted_name(node)
    raise ConfigError(
        f"Cannot use {text!r}: {ast.unparse(node)!r} is not allowed. Values may only hold literals (numbers, strings, "
        "True/False/None, lists, tuples, {...}), dict(key=value, ...) and names such as nn.ReLU"
    )


def _dotted_name(node: ast.AST) -> str | None:
    """:return: ``"a.b.c"`` for a chain of plain names, else None"""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        prefix = _dotted_name(node.value)
        return None if prefix is None else f"{prefix}.{node.attr}"
    return None


def parse_value(text: str) -> Any:
    """
    Parse a value written in Python literal syntax, without ``eval``.

    :param text: ``"3e-4"``, ``"[256, 256]"``, ``"dict(net_arch=[64, 64])"``, ``"auto"``, ``"logs/detector.pt"``, ...
    :return: The value; text without brackets that is not a literal (a path, ``lin_3e-4``) stays a string
    :raises ConfigError: For bracketed code that is not a literal (a call other than ``dict``, a comprehension, ...)
    """
    is_code = any(bracket in text for bracket in "()[]{}")
    try:
        return _literal(ast.parse(text.strip(), mode="eval").body, text)
    except SyntaxError as error:
        if is_code:
            raise ConfigError(f"Cannot parse {text!r}: {error.msg}") from error
    except ConfigError:
        if is_code:
            raise
    return text


def parse_pairs(pairs: Sequence[str]) -> dict[str, Any]:
    """
    :param pairs: ``key:value`` strings, as RL Zoo's ``-params``
    :return: The dict, each value parsed with :func:`parse_value`
    """
    parsed: dict[str, Any] = {}
    for pair in pairs:
        key, separator, value = pair.partition(":")
        if not separator or not key:
            raise ConfigError(f"Expected key:value, got {pair!r}")
        try:
            parsed[key] = parse_value(value)
        except ConfigError as error:
            raise ConfigError(f"{key}: {error}") from error
    return parsed


class StoreDict(argparse.Action):
    """
    ``argparse`` action storing ``key:value`` pairs as a dict (:func:`parse_pairs`).

    In: ``learning_rate:1e-3 policy_kwargs:"dict(net_arch=[64, 64])"``;
    out: ``{"learning_rate": 0.001, "policy_kwargs": {"net_arch": [64, 64]}}``.
    """

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: Any = None):
        try:
            setattr(namespace, self.dest, parse_pairs(values))
        except ConfigError as error:
            parser.error(f"{option_string} {error}")


def add_model_arguments(parser: argparse.ArgumentParser, verb: str, algos: Iterable[str], default_env: str) -> None:
    """
    The flags that name a run folder's model, shared by ``evaluate`` and ``export`` (rl_zoo3 enjoy's names).

    :param parser: The command line's parser
    :param verb: What the command does with the model (``"Load"``, ``"Export"``), for the help texts
    :param algos: The ``--algo`` names
    :param default_env: The default ``--env``
    """
    parser.add_argument("-f", "--folder", default="logs", help="Log folder")
    parser.add_argument("--algo", default="rlad_sac", choices=list(algos), help="Offline algorithm")
    parser.add_argument("--env", default=default_env, help="Dataset id the run was trained on")
    parser.add_argument("--exp-id", type=int, default=0, help="Run id (default: 0, the latest finished run)")
    parser.add_argument("--load-best", action="store_true", help=f"{verb} the best model instead of the final one")
    parser.add_argument("--load-checkpoint", type=int, help=f"{verb} the checkpoint of this gradient step")


def set_num_threads(count: int) -> None:
    """
    Apply a command line's ``--num-threads``.

    :param count: Torch threads, or -1 for torch's default
    :raise ConfigError: For 0 or a count below -1
    """
    if count == 0 or count < -1:
        raise ConfigError(f"--num-threads must be a whole number >= 1, or -1 for torch's default, got {count}")
    if count > 0:
        import torch  # here: the command lines answer --help before torch is loaded

        torch.set_num_threads(count)


def number(text: str) -> int | float:
    """
    ``type=`` of a command line's count that SB3 users write as ``1e6``: an int, else a float (a value that is not a
    whole number, or too large, is left for the tool to refuse by name).

    :param text: The argument
    :return: Its value
    :raise ValueError: For text that is not a number
    """
    try:
        return int(text)
    except ValueError:
        return float(text)


def error_message(error: Exception) -> str:
    """
    :param error: An error a command-line tool reports
    :return: Its message; for an error of the operating system, its reason after the file(s) it names
        (``logs/...: No space left on device``)
    """
    if isinstance(error, OSError) and error.strerror and error.filename is not None:
        files = " -> ".join(str(name) for name in (error.filename, error.filename2) if name is not None)
        return f"{files}: {error.strerror}"
    return str(error)
