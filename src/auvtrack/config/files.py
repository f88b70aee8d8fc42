"""Atomic file output: every file appears whole or not at all, a result set (the files of
one command) appears whole in its folder or not at all, and no value is inf or NaN."""
from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np


def _read_umask() -> int:
    """The process umask, read once at import: from /proc where there is one, else by
    setting and restoring it (which, done later, would race with threads creating files)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


UMASK = _read_umask()
FILE_MODE, DIR_MODE = 0o666 & ~UMASK, 0o777 & ~UMASK  # what open() and mkdir() would give


def fsync_dir(folder: Path) -> None:
    """Make a folder's entries durable (its renames and new files)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _naming(error: BaseException, path: Path) -> BaseException:
    """``error`` naming ``path`` if it is an OSError that names no file (a write on a full
    disk names none), so that its one line says where."""
    if isinstance(error, OSError) and error.filename is None:
        return OSError(error.errno, error.strerror, str(path))
    return error


def atomic_write(path: Path, writer) -> None:
    """Call ``writer(temporary_path)``, fsync the file, rename it over ``path``, fsync the
    folder: ``path`` holds the old content or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        writer(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, FILE_MODE)  # mkstemp's 0600 → the mode open() would give
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        raise _naming(e, path)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def check_output_dir(path: Path, option: str = "--out") -> Path:
    """Raise ``ValueError`` (one line) unless ``path`` is, or can be made, a directory:
    checked before any work so that a run never computes only to fail at writing."""
    path = Path(path)
    try:
        for p in (path, *path.parents):
            if p.exists():
                if not p.is_dir():
                    where = ("exists and is not a directory" if p == path
                             else f"{p} is not a directory")
                    raise ValueError(f"{option} {path}: {where}")
                if not os.access(p, os.W_OK | os.X_OK):
                    raise ValueError(f"{option} {path}: {p} is not writable")
                break
    except OSError as e:  # a name too long, a loop of links, ...
        raise ValueError(f"{option} {path}: {e.strerror or e}") from None
    return path


def _probe(folder: Path, name: str) -> None:
    """Create and remove the temporary that :func:`atomic_write` (and the staging folder of
    :func:`replace_result_set`) would create for ``name`` in ``folder``."""
    fd, probe = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=folder)
    os.close(fd)
    os.unlink(probe)


def make_output_dir(path: Path, option: str = "--out", files=()) -> list[Path]:
    """Create ``path`` (and missing parents) and write probe files: the proof, before any
    work, that results can be written there, under the temporary names they are written
    by (``files`` in ``path``; ``path`` itself staged beside it). Returns the folders it
    created (for :func:`remove_created` when the command then fails)."""
    path = Path(path)
    check_output_dir(path, option)
    created = [p for p in (path, *path.parents) if not p.exists()][::-1]
    try:
        path.mkdir(parents=True, exist_ok=True)
        for name in ("probe", *files):
            _probe(path, name)
        _probe(path.absolute().parent, path.absolute().name)
    except OSError as e:
        remove_created(created)
        raise ValueError(f"{option} {path}: cannot write there: "
                         f"{e.strerror or e}") from None
    return created


def remove_created(created: list[Path]) -> None:
    """Remove the folders :func:`make_output_dir` created, innermost first, if still empty."""
    for p in reversed(created):
        try:
            p.rmdir()
        except OSError as e:
            if e.errno not in (errno.ENOENT, errno.ENAMETOOLONG):  # never made: go on out
                break


def foreign_entries(folder: Path, owned) -> list[str]:
    """Names in ``folder`` that ``owned(name)`` does not claim as a previous result set's."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if not (p.is_file() and owned(p.name)))


_RENAME_EXCHANGE = 2  # renameat2's flag (Linux >= 3.15): swap two paths in one step
_AT_FDCWD = -100


def _renameat2():
    """libc's renameat2, or None where the system has none."""
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError, ImportError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_EXCHANGE = [None, False]  # (renameat2, looked up)


def exchange(a: Path, b: Path) -> bool:
    """Swap the two existing paths ``a`` and ``b`` atomically (renameat2 with
    RENAME_EXCHANGE); False, with nothing changed, where the system or file system cannot."""
    import ctypes

    if not _EXCHANGE[1]:
        _EXCHANGE[:] = [_renameat2(), True]
    fn = _EXCHANGE[0]
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def recover_result_set(folder: Path) -> None:
    """Finish what a killed :func:`replace_result_set` left beside ``folder``: a previous
    set moved aside (``.NAME.*.old/NAME``) is put back if ``folder`` is missing (the new
    set never arrived: roll back), else removed; staging folders (``.NAME.*.part``) are
    removed."""
    folder = Path(folder).absolute()
    parent = folder.parent
    if not parent.is_dir():
        return
    prefix = f".{folder.name}."
    for p in sorted(parent.iterdir()):
        if not (p.name.startswith(prefix) and p.is_dir() and not p.is_symlink()):
            continue
        rest = p.name[len(prefix):]
        if rest.endswith(".old") and "." not in rest[:-4]:
            kept = p / folder.name
            if kept.is_dir() and not folder.exists():
                os.rename(kept, folder)
            shutil.rmtree(p, ignore_errors=True)
        elif rest.endswith(".part") and "." not in rest[:-5]:
            shutil.rmtree(p, ignore_errors=True)


def replace_result_set(folder: Path, files: dict[str, bytes]) -> bool:
    """Make ``files`` the whole content of ``folder``: written and fsynced in a staging
    folder beside it, then swapped in at once (renameat2's RENAME_EXCHANGE where the system
    has it, else two renames that :func:`recover_result_set` completes or rolls back at the
    next start), so that ``folder`` never holds a mix of two result sets and an
    interruption leaves the old set or the new one. Returns whether a previous, non-empty
    set was replaced."""
    folder = Path(folder).absolute()
    folder.parent.mkdir(parents=True, exist_ok=True)
    recover_result_set(folder)
    stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".part", dir=folder.parent))
    old = None
    try:
        for name, data in files.items():
            with open(stage / name, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(stage / name, FILE_MODE)
        os.chmod(stage, DIR_MODE)
        fsync_dir(stage)
        replaced = folder.is_dir() and any(folder.iterdir())
        if folder.is_dir() and exchange(stage, folder):  # one step: old set now at stage
            fsync_dir(folder.parent)
            shutil.rmtree(stage, ignore_errors=True)
            return replaced
        if replaced:
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old",
                                        dir=folder.parent))
            os.rename(folder, old / folder.name)
        elif folder.is_dir():
            folder.rmdir()
        os.rename(stage, folder)
        fsync_dir(folder.parent)
    except BaseException as e:
        shutil.rmtree(stage, ignore_errors=True)
        if old is not None and (old / folder.name).exists() and not folder.exists():
            os.rename(old / folder.name, folder)
        raise _naming(e, folder)
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return replaced


def _clean(value):
    """JSON-safe: numpy scalars to Python, non-finite floats to null (the verdict beside
    them says why: a run that diverged has no finite RMS error)."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_key(k: str) -> str:
    """A TOML key: bare where it may be, else quoted."""
    return k if _BARE_KEY.fullmatch(k) else json.dumps(k, ensure_ascii=False)


def toml_value(v, infinite: bool = True) -> str:
    """A TOML value (inline tables and arrays for nested data); inf as TOML's inf, or
    refused unless ``infinite``; NaN refused."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or (math.isinf(v) and not infinite):
            raise ValueError(f"not a finite number: {v!r}")
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x, infinite) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x, infinite)}"
                                for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_json(value) -> str:
    return json.dumps(_clean(value), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def _cell(v, spec: str):
    """A CSV cell: floats to ``spec`` digits, a non-finite float as an empty (missing) cell."""
    if isinstance(v, (float, np.floating)):
        return format(v, spec) if math.isfinite(v) else ""
    return v


def csv_text(columns: dict[str, np.ndarray]) -> str:
    """CSV with a header row; floats written with 12 significant digits."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(columns)
    w.writerow(names)
    w.writerows(zip(*(_cells(np.asarray(columns[n]), ".12g") for n in names)))
    return buf.getvalue()


def _cells(col: np.ndarray, spec: str) -> list:
    """The cells of one column (:func:`_cell` of each value; a float column at once)."""
    if col.dtype.kind == "f":
        return [format(v, spec) if math.isfinite(v) else "" for v in col.tolist()]
    return [_cell(v, spec) for v in col]


def csv_rows_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(v, ".10g") for k, v in r.items()})
    return buf.getvalue()
