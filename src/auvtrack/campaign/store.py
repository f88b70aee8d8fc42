"""The campaign directory: chunk files written whole, checked on resume, then combined.

::

    OUT/chunks/runs-0000000-0000250.nc   one file per finished chunk (atomic: temp + rename)
    OUT/results.nc                       all runs (written once every chunk is there)
    OUT/summary.csv                      one row per run: inputs, verdict, metrics
    OUT/aggregate.json, OUT/figure.png   statistics and their figure
    OUT/spec.json                        the campaign as run (canonical spec and hash)

A file is written to a temporary name beside its target, flushed to disk and renamed:
a killed process leaves at worst a ``.*.part`` file, removed on the next start. A
lock (``OUT/.lock``, ``flock``) keeps two processes from writing the same directory.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import re
from pathlib import Path

import numpy as np
import xarray as xr

from .. import io
from ..config import ConfigError
from .chunks import FORMAT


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


def check_chunk(ds: xr.Dataset, path: Path, spec_hash: str, code: str, start: int,
                stop: int) -> None:
    """Refuse a chunk of another campaign or of other simulator code."""
    a = ds.attrs
    if a.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an auvtrack campaign chunk ({a.get('format')!r})")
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
                or attrs.get("format") != FORMAT:
            check_chunk(xr.Dataset(attrs=attrs), p, spec_hash, code, 0, 0)


@contextlib.contextmanager
def locked(out: Path):
    """Hold an exclusive lock on OUT for the duration (released if the process dies)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / ".lock"
    while True:
        f = open(path, "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise ConfigError(f"{out}: another campaign process is writing there") from None
        if path.exists() and os.stat(path).st_ino == os.fstat(f.fileno()).st_ino:
            break  # the lock is on the file that is at the path (not one just removed)
        f.close()
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
        f.close()
