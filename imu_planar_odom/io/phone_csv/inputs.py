"""
Expand what the caller passed (an export folder, a zip of it, or CSV files) into CSV sources.

A :class:`Source` opens itself and names itself in messages (``export.zip/Accelerometer.csv``
for a zip member). What is refused: docs/recordings.md, *Choosing the files*.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
import io
from pathlib import Path, PurePosixPath
from typing import BinaryIO, TextIO
import zipfile
import zlib

from imu_planar_odom.io.errors import InputError

#: Name of the phyphox metadata subfolder: its files belong to the recording one level up.
META_DIR = 'meta'

#: Text encoding of every phone export; ``-sig`` drops a UTF-8 byte-order mark.
ENCODING = 'utf-8-sig'

#: Suffixes of rosbag2 storage files, which are bags, not phone exports.
BAG_SUFFIXES = ('.mcap', '.db3')

#: What reading a damaged zip member raises (bad CRC, bad deflate data, cut short).
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError)


def _unreadable(label: Path | str, err: OSError) -> InputError:
    """Return the InputError for a file or folder the OS cannot read."""
    return InputError(label, f'cannot read it ({err.strerror or err}): expected a readable '
                      'export folder, zip or CSV file')


@dataclass(frozen=True)
class Source:
    """
    One CSV file to read, on disk or inside a zip.

    :param label: how messages name it: a path, or ``zip path/member``.
    :param name: the file's base name, e.g. ``Gyroscope.csv``.
    :param group: the recording folder it belongs to (``meta/`` folded into its parent), or
        ``''`` for files the caller named one by one (they form one recording).
    :param size: size in bytes (uncompressed for zip members).
    :param mtime_ns: modification time of the file (of the zip for members), UTC epoch ns.
    :param explicit: the caller named this file directly (not found by scanning a folder/zip).
    :param path: the file on disk, or the zip holding it.
    :param member: the member name inside the zip, or ``None`` for a plain file.
    """

    label: str
    name: str
    group: str
    size: int
    mtime_ns: int
    explicit: bool
    path: Path
    member: str | None = None

    @contextmanager
    def open_text(self) -> Iterator[TextIO]:
        """
        Open the file as text with universal newlines kept for the csv module.

        :raises InputError: as :meth:`open_bytes`.
        """
        with self.open_bytes() as raw:
            yield io.TextIOWrapper(raw, encoding=ENCODING, newline='')

    @contextmanager
    def open_bytes(self) -> Iterator[BinaryIO]:
        """
        Open the file as bytes.

        :raises InputError: the OS cannot read the file, or a zip member's data is corrupted
            (bad CRC, bad compressed data).
        """
        try:
            if self.member is None:
                with open(self.path, 'rb') as f:
                    yield f
                return
            with zipfile.ZipFile(self.path) as zf, zf.open(self.member) as raw:
                yield raw
        except _ZIP_ERRORS as err:
            raise InputError(self.label, f'corrupted zip member ({err}): expected the zip of '
                             'a phone export, as the app wrote it') from err
        except OSError as err:
            raise _unreadable(self.label, err) from err


def _hidden(parts: Sequence[str]) -> bool:
    """Return True for macOS/hidden clutter such as ``__MACOSX/`` or ``._file.csv``."""
    return any(p.startswith('.') or p == '__MACOSX' for p in parts)


def _group_of(parent: PurePosixPath) -> str:
    """Return the recording folder of a file whose parent folder is ``parent``."""
    if parent.name == META_DIR:
        parent = parent.parent
    return str(parent)


def _is_csv(name: str) -> bool:
    """Return True when the file name ends in ``.csv`` (any case)."""
    return name.lower().endswith('.csv')


def _zip_sources(path: Path) -> list[Source]:
    """Return the CSV members of the zip ``path``."""
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as err:
        raise InputError(path, f'not a readable zip file ({err}): truncated or corrupted? '
                         'expected the zip of a phone export') from err
    mtime_ns = path.stat().st_mtime_ns
    out = []
    with zf:
        for info in sorted(zf.infolist(), key=lambda i: i.filename):
            member = PurePosixPath(info.filename)
            if info.is_dir() or not _is_csv(member.name) or _hidden(member.parts):
                continue
            out.append(Source(label=f'{path}/{info.filename}', name=member.name,
                              group=f'{path}/{_group_of(member.parent)}', size=info.file_size,
                              mtime_ns=mtime_ns, explicit=False, path=path,
                              member=info.filename))
    return out


def _folder_sources(path: Path) -> list[Source]:
    """Return the CSV files anywhere below the folder ``path``."""
    out = []
    for f in sorted(path.rglob('*')):
        rel = f.relative_to(path)
        if not f.is_file() or not _is_csv(f.name) or _hidden(rel.parts):
            continue
        st = f.stat()
        group = _group_of(PurePosixPath(rel.as_posix()).parent)
        out.append(Source(label=str(f), name=f.name, group=f'{path}/{group}', size=st.st_size,
                          mtime_ns=st.st_mtime_ns, explicit=False, path=f))
    return out


def expand_inputs(inputs: Sequence[Path | str]) -> list[Source]:
    """
    Expand folders and zips into their CSV files; keep files named directly.

    :param inputs: export folders, zips of them, or CSV files (any name ending).
    :returns: the sources, folders/zips in sorted member order.
    :raises InputError: a path does not exist or cannot be read, a zip is unreadable, a path
        is a rosbag2 bag, or no CSV file was found.
    """
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    if not inputs:
        raise InputError('.', 'no input given: expected an export folder, a zip or CSV files')
    out: list[Source] = []
    for item in inputs:
        path = Path(item)
        try:
            found = _expand(path)
        except OSError as err:
            raise _unreadable(path, err) from err
        out.extend(found)
    return out


def _expand(path: Path) -> list[Source]:
    """Return the CSV sources of one input path (see :func:`expand_inputs`)."""
    if (path.is_file() and path.suffix.lower() in BAG_SUFFIXES) or (
            path.is_dir() and (path / 'metadata.yaml').is_file()):
        raise InputError(path, 'a rosbag2 bag, not a phone-app export: expected an export '
                         'folder, a zip of it, or CSV files (track reads bags)')
    if path.is_dir():
        found = _folder_sources(path)
    elif path.is_file() and not _is_csv(path.name) and (
            path.suffix.lower() == '.zip' or zipfile.is_zipfile(path)):
        found = _zip_sources(path)
    elif path.is_file():
        st = path.stat()
        found = [Source(label=str(path), name=path.name, group='', size=st.st_size,
                        mtime_ns=st.st_mtime_ns, explicit=True, path=path)]
    else:
        raise InputError(path, 'no such file or folder: expected an export folder, a zip '
                         'of it, or CSV files')
    if not found:
        raise InputError(path, 'no CSV file found: expected an export folder or a zip '
                         'holding the CSV files of one recording')
    return found
