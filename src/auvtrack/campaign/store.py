"""The campaign directory: chunk files written whole, checked on resume, then combined.

::

    OUT/chunks/runs-0000000-0000250.nc   one file per finished chunk (atomic: temp + rename)
    OUT/chunks/runs-...nc.sha256         its content hash: a chunk changed since is recomputed
    OUT/results.nc                       all runs (written once every chunk is there)
    OUT/summary.csv                      one row per run: inputs, verdict, metrics
    OUT/summary.csv-metadata.json        its columns' units and the provenance
    OUT/aggregate.json, OUT/figure.png   statistics and their figure
    OUT/spec.json                        the campaign as run (canonical spec and hash)

A file is written to a temporary name beside its target, flushed to disk and renamed,
with Ctrl-C held back until it is in place: a killed process leaves at worst a
``.*.part`` file, removed on the next start. The five final files are swapped in
together (:func:`replace_final_files`): OUT holds the old set or the new one. A lock (``OUT/.lock``, ``filelock``) keeps
two processes from writing the same directory.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import signal
import stat
import tempfile
import threading
from pathlib import Path

import numpy as np
import xarray as xr

from auvtrack.config import files as io
from auvtrack.schema import ConfigError
from auvtrack.core.rng import NOISE_STREAM_VERSION
from auvtrack.campaign.chunks import FORMAT


def _engine() -> str:
    """netCDF4 if installed, else h5netcdf (which writes only with h5py)."""
    import importlib.util

    if importlib.util.find_spec("netCDF4") is not None:
        return "netcdf4"
    return "h5netcdf"


ENGINE = _engine()
CHUNK_DIR = "chunks"
_PART = re.compile(r"^\..+\.part$")


def chunk_path(out: Path, start: int, stop: int) -> Path:
    return Path(out) / CHUNK_DIR / f"runs-{start:07d}-{stop:07d}.nc"


def write_netcdf(path: Path, ds: xr.Dataset) -> None:
    """Write ``ds`` to ``path`` atomically (never a truncated file at ``path``)."""
    io.atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine=ENGINE))


def read_netcdf(path: Path) -> xr.Dataset:
    """Load a whole NetCDF file into memory (and close it)."""
    with xr.open_dataset(path, engine=ENGINE) as ds:
        return ds.load()


def remove_partials(out: Path) -> int:
    """Delete temporary files a killed process left; returns how many."""
    n = 0
    for folder in (Path(out), Path(out) / CHUNK_DIR):
        if folder.is_dir():
            for p in folder.iterdir():
                if _PART.match(p.name):
                    p.unlink(missing_ok=True)
                    n += 1
    return n


def _check_stream(where, version) -> None:
    if int(version) != NOISE_STREAM_VERSION:
        raise ConfigError(f"{where}: computed with noise stream version {version}, this "
                          f"auvtrack draws version {NOISE_STREAM_VERSION}; a campaign cannot "
                          "resume across noise-stream versions: use another --out or delete "
                          "that directory")


def check_chunk(ds: xr.Dataset, path: Path, spec_hash: str, code: str, start: int,
                stop: int) -> None:
    """Refuse a chunk of another campaign or of other simulator code."""
    a = ds.attrs
    if a.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an auvtrack campaign chunk ({a.get('format')!r})")
    _check_stream(path, a.get("noise_stream_version", 1))
    if a.get("spec_hash") != spec_hash:
        raise ConfigError(f"{path}: belongs to another campaign (spec hash "
                          f"{a.get('spec_hash')}, this spec {spec_hash}); use another --out "
                          "or delete that directory")
    if a.get("code_fingerprint") != code:
        raise ConfigError(f"{path}: computed by other simulator code (fingerprint "
                          f"{a.get('code_fingerprint')}, this code {code}); use another "
                          "--out or delete that directory")
    runs = ds["run"].values
    if (int(a.get("run_start", -1)), int(a.get("run_stop", -1))) != (start, stop) \
            or not np.array_equal(runs, np.arange(start, stop)):
        raise ConfigError(f"{path}: holds runs other than [{start}, {stop})")


def foreign_chunks(out: Path, spec_hash: str, code: str) -> None:
    """Fail early (before computing) if OUT/chunks holds another campaign's files."""
    folder = Path(out) / CHUNK_DIR
    if not folder.is_dir():
        return
    for p in sorted(folder.glob("runs-*.nc")):
        try:
            with xr.open_dataset(p, engine=ENGINE) as ds:
                attrs = dict(ds.attrs)
        except (OSError, ValueError):
            continue  # unreadable: recomputed when its turn comes
        if attrs.get("spec_hash") != spec_hash or attrs.get("code_fingerprint") != code \
                or attrs.get("format") != FORMAT \
                or attrs.get("noise_stream_version", 1) != NOISE_STREAM_VERSION:
            check_chunk(xr.Dataset(attrs=attrs), p, spec_hash, code, 0, 0)


@contextlib.contextmanager
def locked(out: Path):
    """Hold an exclusive lock on OUT for the duration (released if the process dies)."""
    from filelock import FileLock, Timeout

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = FileLock(out / ".lock", timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise ConfigError(f"{out}: another campaign process is writing there") from None
    try:
        yield
    finally:
        lock.release()


@contextlib.contextmanager
def uninterrupted():
    """Hold Ctrl-C back while a file is written and renamed into place (in the main thread):
    the interruption is raised once the block is done, so no write is cut in the middle of
    a library call."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *_: caught.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            raise KeyboardInterrupt


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def hash_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def write_chunk(path: Path, ds: xr.Dataset) -> None:
    """A chunk file and, after it, its content hash (a chunk without one is recomputed)."""
    with uninterrupted():
        write_netcdf(path, ds)
        io.atomic_write_text(hash_path(path), _sha256(path) + "\n")


def chunk_intact(path: Path) -> bool:
    """The chunk file is the one written with its hash."""
    h = hash_path(path)
    return h.is_file() and h.read_text().strip() == _sha256(path)


DISK_FULL_BYTES = 64 << 20  # a write failing with less free than this: the disk is full


class DiskFull(ConfigError):
    """The disk holding a campaign is full (one line; the campaign resumes)."""


@contextlib.contextmanager
def disk_full_is_one_line(out: Path):
    """Turn a write that failed for want of space (ENOSPC, or the NetCDF library's "HDF
    error" on a nearly full disk) into :class:`DiskFull`."""
    try:
        yield
    except (OSError, RuntimeError) as e:
        try:
            free = shutil.disk_usage(out).free
        except OSError:
            free = None
        no_space = isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT)
        if not (no_space or (free is not None and free < DISK_FULL_BYTES
                             and ("HDF" in str(e) or "NetCDF" in str(e)))):
            raise
        left = f", {free:,} bytes free" if free is not None else ""
        raise DiskFull(f"the disk is full at {out}{left}: finished chunks are kept and no "
                       "partial file is left; free some space and run the same command "
                       "again to resume") from None


CAMPAIGN_FILES = ("chunks", "results.nc", "summary.csv", "summary.csv-metadata.json",
                  "aggregate.json", "figure.png", "spec.json", ".lock")
FINAL_FILES = ("summary.csv", "summary.csv-metadata.json", "aggregate.json", "figure.png",
               "results.nc")


def _carry_over(source: Path, target: Path, skip=lambda name: False) -> None:
    """``target`` (a new folder) made to hold what ``source`` holds but the names ``skip``
    claims, each file hard-linked (the same file, nothing copied; copied where the file
    system has no hard links)."""
    for p in source.iterdir():
        if skip(p.name):
            continue
        if p.is_dir() and not p.is_symlink():
            (target / p.name).mkdir(mode=stat.S_IMODE(p.stat().st_mode))
            _carry_over(p, target / p.name)
            io.fsync_dir(target / p.name)
        else:
            try:
                os.link(p, target / p.name, follow_symlinks=False)
            except OSError as e:
                if e.errno not in (errno.EPERM, errno.EXDEV, errno.ENOTSUP, errno.EOPNOTSUPP,
                                   errno.EMLINK):
                    raise
                shutil.copy2(p, target / p.name, follow_symlinks=False)


def replace_final_files(out: Path, files: dict[str, bytes], results: xr.Dataset | None = None,
                        final: tuple[str, ...] = FINAL_FILES) -> None:
    """Make ``files`` and ``results`` (as results.nc, if given) OUT's final files (the names
    ``final``: a campaign's by default; a tuning study's too), swapped in at once
    with the rest of OUT unchanged (chunks, spec.json, replays, and ``.lock``, linked so
    that the lock holds): a staging folder beside OUT is given them and a hard link to
    every other entry of OUT, fsynced, then exchanged with OUT in one step
    (:func:`config.files.exchange`, renameat2's RENAME_EXCHANGE), else by two renames
    that :func:`config.files.recover_result_set` completes or rolls back at the next
    start. A kill at any point leaves OUT with the whole old set or the whole new one.
    Where OUT is a mount point (it cannot be renamed) the files are replaced one by one,
    results.nc last."""
    out = Path(out).absolute()
    if out.stat().st_dev != out.parent.stat().st_dev:
        for name in final:
            (out / name).unlink(missing_ok=True)
        for name, data in files.items():
            io.atomic_write_bytes(out / name, data)
        if results is not None:
            write_netcdf(out / "results.nc", results)
        return
    io.recover_result_set(out)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    old = None
    try:
        _carry_over(out, stage, skip=lambda name: name in final or _PART.match(name))
        for name, data in files.items():
            with open(stage / name, "wb") as f:
                f.write(data)
        written = tuple(files)
        if results is not None:
            results.to_netcdf(stage / "results.nc", engine=ENGINE)
            written += ("results.nc",)
        for name in written:
            with open(stage / name, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(stage / name, io.FILE_MODE)
        os.chmod(stage, stat.S_IMODE(out.stat().st_mode))
        io.fsync_dir(stage)
        if io.exchange(stage, out):  # one step: the old set is now at stage
            io.fsync_dir(out.parent)
            shutil.rmtree(stage, ignore_errors=True)
            return
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
        os.rename(out, old / out.name)
        os.rename(stage, out)
        io.fsync_dir(out.parent)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if old is not None and (old / out.name).exists() and not out.exists():
            os.rename(old / out.name, out)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def check_folder(out: Path, spec_hash: str) -> None:
    """Refuse an OUT that holds anything but this campaign's files (a folder of another
    campaign, or unrelated files): two campaigns' results are never mixed."""
    out = Path(out)
    if not out.is_dir():
        return
    for p in sorted(out.iterdir()):
        if p.name not in CAMPAIGN_FILES and not _PART.match(p.name) \
                and not (p.is_dir() and re.fullmatch(r"replay-\d+", p.name)):
            raise ConfigError(f"--out {out}: not empty and holds {p.name!r}, which is not a "
                              "file of a campaign; give an empty or new folder (a campaign's "
                              "own folder is resumed)")
    record = out / "spec.json"
    if record.is_file():
        try:
            data = json.loads(record.read_text())
        except (OSError, ValueError):
            data = {}
        _check_stream(out, data.get("provenance", {}).get("noise_stream_version", 1))
        if data.get("spec_hash") != spec_hash:
            raise ConfigError(f"{out}: belongs to another campaign (spec hash "
                              f"{data.get('spec_hash')}, this spec {spec_hash}); use another "
                              "--out or delete that directory")
