"""Writing files so that a path only ever names a complete file."""

import hashlib
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

# Read once: os.umask can only be read by setting it, which would race with other threads creating files
_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """
    A temporary path beside ``path`` to write to: when the block ends without an error it is flushed to disk and
    renamed over ``path``, with the permissions a plain ``open(path, "w")`` would give (``path``'s own if it exists,
    else those the umask allows); after an error it is removed and ``path`` is left as it was.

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
        os.chmod(partial, _plain_file_mode(path))
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def _plain_file_mode(path: Path) -> int:
    """:return: The permissions ``open(path, "w")`` leaves ``path`` with (``mkstemp`` makes its files private)"""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        return 0o666 & ~_UMASK


def write_text(path: str | os.PathLike, text: str) -> None:
    """
    Write a text file atomically (:func:`atomic_path`).

    :param path: The file
    :param text: Its content
    """
    with atomic_path(path) as partial:
        partial.write_text(text)


def file_sha256(path: str | os.PathLike) -> str:
    """
    :param path: A file
    :return: The SHA-256 of its bytes, in hexadecimal
    """
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()
