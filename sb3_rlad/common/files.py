"""Writing files so that a path only ever names a complete file."""

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """
    A temporary path beside ``path`` to write to: when the block ends without an error it is flushed to disk and
    renamed over ``path``; after an error it is removed and ``path`` is left as it was.

    :param path: The destination file (its folder is created if needed)
    :param suffix: Ending of the temporary name; default: ``path``'s own (``np.savez`` and SB3's ``save()``
        append theirs to a name without it)
    :return: The temporary path (an empty file)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix
    )
    os.close(descriptor)
    partial = Path(name)
    try:
        yield partial
        with open(partial, "rb") as file:
            os.fsync(file.fileno())
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """
    Write a text file atomically (:func:`atomic_path`).

    :param path: The file
    :param text: Its content
    """
    with atomic_path(path) as partial:
        partial.write_text(text)
