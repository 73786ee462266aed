"""Writing files so that a path only ever names a complete file, and reading files from elsewhere within bounds."""

import hashlib
import io
import math
import os
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

# The .npy format versions read_npz reads (the ones np.save writes for arrays of numbers)
NPY_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}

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
    :raise OSError: When writing fails (a full disk, ...): one that names no file, or the temporary one, names ``path``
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
    except OSError as error:
        partial.unlink(missing_ok=True)
        if error.filename in (None, name):
            raise OSError(error.errno, error.strerror or str(error), str(path)) from error
        raise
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


class FileContentError(ValueError):
    """A file whose content cannot be used: corrupt, beyond a size limit or lacking a field; the message names it."""


def check_zip_size(archive: zipfile.ZipFile, limit: int, label: str) -> None:
    """
    :param archive: An open zip
    :param limit: The most bytes its entries may hold together once decompressed
    :param label: The zip's name in messages
    :raise FileContentError: When the entries declare more than ``limit`` bytes
    """
    declared = sum(info.file_size for info in archive.infolist())
    if declared > limit:
        raise FileContentError(f"{label}: its entries declare {declared:,} bytes decompressed, more than the limit {limit:,}")


def read_zip_entry(archive: zipfile.ZipFile, name: str, limit: int, label: str) -> bytes:
    """
    Read a zip entry of at most ``limit`` bytes once decompressed: its declared size is checked before anything
    is read, and no more than it is read (the declared size can lie: an entry that holds more fails its checksum
    there, and decompressing stops).

    :param archive: An open zip
    :param name: The entry (``KeyError`` when the zip has none of that name)
    :param limit: The most bytes it may hold
    :param label: The zip's name in messages
    :return: Its bytes
    :raise FileContentError: When it declares more than ``limit`` bytes
    """
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise FileContentError(f"{label}: entry {name!r} declares {info.file_size:,} bytes decompressed, more than {limit:,}")
    with archive.open(info) as stream:
        return stream.read(info.file_size)


def read_npz(path: str | os.PathLike, limit: int) -> dict[str, np.ndarray]:
    """
    ``np.load`` of an ``.npz`` file from elsewhere: arrays of numbers only, each entry's declared shape checked
    against the bytes it holds before anything is allocated.

    :param path: The file
    :param limit: The most bytes its arrays may hold together
    :return: Its arrays by name
    :raise FileContentError: For a file that is no ``.npz`` of arrays of numbers, or beyond ``limit``
    """
    try:
        with zipfile.ZipFile(path) as archive:
            check_zip_size(archive, limit, str(path))
            return {
                name.removesuffix(".npy"): _npy_array(read_zip_entry(archive, name, limit, str(path)), f"{path}: {name!r}")
                for name in archive.namelist()
            }
    except (zipfile.BadZipFile, EOFError, zlib.error) as error:
        raise FileContentError(f"{path} is not a readable .npz file: {error}") from error


def _npy_array(content: bytes, label: str) -> np.ndarray:
    """:return: The array of a ``.npy`` file's bytes, refused when its header declares more than the bytes hold"""
    stream = io.BytesIO(content)
    try:
        shape, _, dtype = NPY_HEADER_READERS[np.lib.format.read_magic(stream)](stream)
    except (KeyError, ValueError) as error:
        raise FileContentError(f"{label} is not a .npy array of format 1.0 or 2.0 ({error!r})") from error
    if dtype.hasobject:
        raise FileContentError(f"{label} holds Python objects (dtype {dtype}), not numbers")
    declared = math.prod(shape) * dtype.itemsize
    if min(shape, default=0) < 0 or declared > len(content) - stream.tell():
        raise FileContentError(f"{label} declares shape {shape} ({declared:,} bytes) but holds {len(content):,} bytes")
    stream.seek(0)
    return np.lib.format.read_array(stream, allow_pickle=False)
