"""One file format for learned artifacts: numeric arrays and a JSON header in an ``.npz``.

The SafetyModel (``core/model.py``), the Q-table (``learning/qlearning.py``) and the MLP policy
(``learning/mlp_policy.py``) all store a JSON header (format name, version, the rest) as a
``uint8`` array ``header`` beside plain numeric arrays, one ``.npy`` member each in a deflated
zip, which ``numpy.load(path, allow_pickle=False)`` also reads.

``write_npz`` writes such a file atomically (a temporary file in the same directory, then a
rename). ``read_npz`` trusts nothing in the file: every member's ``.npy`` header (dtype, shape)
is read and checked against the caller's expectations and a byte budget before a byte of data
is allocated, object arrays (pickle) are refused, and any problem, whatever the file holds, is
a one-line :class:`ModelFormatError` naming the file (or the ``OSError`` of opening it).
"""
from __future__ import annotations

import errno
import io
import json
import math
import os
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError, ModelFormatError

#: Longest JSON header a file may declare, in bytes.
MAX_HEADER_BYTES = 16 * 2**20
#: Default budget for all arrays of one file, in bytes.
DEFAULT_MAX_BYTES = 4 * 2**30

T = TypeVar('T')
#: ``shape -> problem`` ('' when the shape is fine).
ShapeCheck = Callable[[tuple[int, ...]], str]

_DECODE_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError,
                  ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError,
                  MemoryError, RecursionError, NotImplementedError, UnicodeError)


def short(value: Any, limit: int = 160) -> str:
    """Return a one-line, bounded rendering of a value or an exception for error messages."""
    text = str(value) if isinstance(value, BaseException) else repr(value)
    if isinstance(value, BaseException) and not text:
        text = type(value).__name__
    text = ' '.join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + '...'


def write_npz(path: str | os.PathLike[str], header: Mapping[str, Any],
              arrays: Mapping[str, NDArray[Any]], *, what: str) -> Path:
    """Write ``header`` (as JSON) and ``arrays`` to ``path`` atomically; return the path.

    ``what`` names the artifact in error messages (``model``, ``Q-table``, ``policy``).

    Raises:
        ConfigError: ``path`` names no file (empty, ``/``, ``.``, ending in a separator), or the
            header is not plain JSON (NaN, infinity, objects).
        OSError: ``path`` is a directory, or cannot be written; the message names it.

    """
    text = os.fspath(path)
    target = Path(text)
    if not text or text.endswith(('/', os.sep)) or target.name in ('', '.', '..'):
        raise ConfigError(f'cannot save the {what} to {text!r}: not a file name')
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, f'cannot save the {what} to {target}: it is a '
                                'directory', str(target))
    try:
        raw = json.dumps(dict(header), sort_keys=True, allow_nan=False).encode('utf-8')
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'cannot save the {what} to {target}: its header (metadata, spec) is '
                          f'not plain JSON: {exc}') from None
    members = {'header': np.frombuffer(raw, dtype=np.uint8), **arrays}
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                   dir=target.parent if str(target.parent) else '.')
        with os.fdopen(fd, 'wb') as fh:
            _write_members(fh, members)
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        raise type(exc)(exc.errno, f'cannot save the {what} to {target}: '
                        f'{exc.strerror or exc}', str(target)) from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return target


def read_npz(path: str | os.PathLike[str], what: str, load: Callable[[NpzReader], T], *,
             max_bytes: int = DEFAULT_MAX_BYTES) -> T:
    """Open ``path`` and return ``load(reader)``; every problem is a ModelFormatError.

    ``load`` reads the header (:meth:`NpzReader.header`) and the arrays it needs
    (:meth:`NpzReader.read`) and builds the artifact; a ``ModelFormatError`` it raises gets
    the file's name, any other decoding error becomes one ("corrupt or truncated").

    Raises:
        ModelFormatError: the file is missing, not such a file, corrupt, truncated, too large,
            or of another format or version; the one-line message names the file.
        OSError: the file exists but cannot be opened (e.g. permission denied).

    """
    p = Path(path)
    if not p.is_file():
        raise ModelFormatError(f'{what} file {p} does not exist or is not a file')
    with open(p, 'rb') as fh:
        try:
            with NpzReader.open(p, fh, what, max_bytes) as reader:
                return load(reader)
        except ModelFormatError as exc:
            if str(p) in str(exc):
                raise
            raise ModelFormatError(f'{what} file {p}: {exc}') from None
        except _DECODE_ERRORS as exc:
            raise ModelFormatError(
                f'{what} file {p} is corrupt or truncated: {short(exc)}') from None


class NpzReader:
    """The members of one open ``.npz``, read one by one against a byte budget."""

    def __init__(self, path: Path, zf: zipfile.ZipFile, what: str, max_bytes: int) -> None:
        """Wrap an open archive (use :meth:`open`)."""
        self.path = path
        self.what = what
        self.budget = int(max_bytes)
        self._zf = zf
        #: the array names present (member names without ``.npy``).
        self.names = frozenset(n[:-4] for n in zf.namelist() if n.endswith('.npy'))

    @classmethod
    def open(cls, path: Path, fh: IO[bytes], what: str, max_bytes: int) -> _Open:
        """Return a context manager over the archive in ``fh`` (refusing what is no .npz)."""
        if not zipfile.is_zipfile(fh):
            fh.seek(0)
            if fh.read(6) == b'\x93NUMPY':
                raise ModelFormatError(f'{what} file {path}: a plain .npy array, not an .npz '
                                       'file')
            raise ModelFormatError(f'{what} file {path}: corrupt or truncated: not a zip '
                                   'archive')
        fh.seek(0)
        return _Open(cls, path, zipfile.ZipFile(fh), what, max_bytes)

    def fail(self, message: str) -> ModelFormatError:
        """Return a ModelFormatError ``<what> file <path>: message``."""
        return ModelFormatError(f'{self.what} file {self.path}: {message}')

    def require(self, names: Iterable[str]) -> None:
        """Raise a ModelFormatError when any of ``names`` is not an array of the file."""
        missing = [k for k in names if k not in self.names]
        if missing:
            raise self.fail(f'lacks arrays {missing}')

    def header(self, format_name: str, versions: Iterable[int]) -> dict[str, Any]:
        """Return the JSON header after checking its format name and version."""
        readable = list(versions)
        if not self.names:
            raise self.fail(f'a zip archive without .npy members, not a {format_name} file')
        self.require(['header'])
        raw = self.read('header', 'iu', lambda shape: (
            'expected a byte vector' if len(shape) != 1 else
            f'longer than {MAX_HEADER_BYTES} bytes' if shape[0] > MAX_HEADER_BYTES else ''))
        try:
            text = raw.astype(np.uint8).tobytes().decode('utf-8')
            header = json.loads(text, parse_constant=_reject_constant)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise self.fail(f'unreadable header: {short(exc)}') from None
        except ModelFormatError as exc:
            raise self.fail(str(exc)) from None
        if not isinstance(header, dict) or header.get('format') != format_name:
            raise ModelFormatError(f'{self.path} is not a {format_name} file')
        if header.get('version') not in readable:
            raise ModelFormatError(
                f'{self.path} has format version {short(header.get("version"), 40)}; this '
                f'build reads versions {readable}')
        return header

    def npy_header(self, name: str) -> tuple[tuple[int, ...], np.dtype[Any], bool, int]:
        """Return shape, dtype, Fortran order and data size of a member, from its header."""
        info = self._zf.getinfo(name + '.npy')
        with self._zf.open(info) as member:
            version = np.lib.format.read_magic(member)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
            else:
                raise self.fail(f'array {name} has unsupported .npy version {version}')
            offset = member.tell()
        if dtype.hasobject or dtype.kind not in 'biuf' or dtype.subdtype is not None:
            raise self.fail(f'array {name} has dtype {dtype}, not a plain numeric type')
        if not all(isinstance(n, int) and n >= 0 for n in shape):
            raise self.fail(f'array {name} has a malformed shape {short(shape, 60)}')
        nbytes = math.prod(shape) * dtype.itemsize
        if nbytes != info.file_size - offset:
            raise self.fail(f'array {name} declares shape {shape} ({nbytes} bytes) but its '
                            f'member holds {info.file_size - offset} bytes of data')
        if nbytes > self.budget:
            raise self.fail(f'array {name} of shape {shape} ({nbytes} bytes) exceeds the '
                            f'remaining budget of {self.budget} bytes')
        return shape, dtype, fortran, nbytes

    def read(self, name: str, kinds: str = 'biuf',
             shape_ok: ShapeCheck | None = None) -> NDArray[Any]:
        """Return a member's array after checking its dtype kind and ``shape_ok(shape)``."""
        if name not in self.names:
            raise self.fail(f'lacks arrays {[name]}')
        shape, dtype, fortran, nbytes = self.npy_header(name)
        if dtype.kind not in kinds:
            raise self.fail(f'array {name} has dtype {dtype}; expected kind {kinds!r}')
        problem = shape_ok(shape) if shape_ok is not None else ''
        if problem:
            raise self.fail(f'array {name} has shape {shape}: {problem}')
        data = bytearray(nbytes)  # writable, so the array is too
        with self._zf.open(name + '.npy') as member:
            _skip_npy_header(member)
            got = cast(io.BufferedIOBase, member).readinto(data)
            if got != nbytes or member.read(1):
                raise self.fail(f'array {name} is truncated or has trailing bytes')
        self.budget -= nbytes
        array = np.frombuffer(data, dtype=dtype)
        return array.reshape(shape, order='F' if fortran else 'C')


class _Open:
    """``with NpzReader.open(...) as reader``: closes the archive afterwards."""

    def __init__(self, cls: type[NpzReader], path: Path, zf: zipfile.ZipFile, what: str,
                 max_bytes: int) -> None:
        self._zf = zf
        self._reader = cls(path, zf, what, max_bytes)

    def __enter__(self) -> NpzReader:
        return self._reader

    def __exit__(self, *exc: object) -> None:
        self._zf.close()


def _write_members(fh: IO[bytes], arrays: Mapping[str, NDArray[Any]]) -> None:
    with zipfile.ZipFile(fh, 'w', compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for name, array in arrays.items():
            with zf.open(name + '.npy', 'w', force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(array),
                                          allow_pickle=False)


def _skip_npy_header(member: IO[bytes]) -> None:
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        np.lib.format.read_array_header_1_0(member)
    else:
        np.lib.format.read_array_header_2_0(member)


def _reject_constant(name: str) -> Any:
    raise ModelFormatError(f'non-finite number {name} in the JSON header')
