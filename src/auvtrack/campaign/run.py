"""Running a campaign: chunk by chunk, in this process or on a Dask cluster, resumable.

The result never depends on where or in how many pieces it was computed: every run's
inputs and noise are functions of (seed, run index), and each chunk is simulated by the
same :func:`~auvtrack.campaign.chunks.compute_chunk`.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import xarray as xr

from auvtrack.config import files as io
from auvtrack.config.provenance import provenance
from auvtrack.schema import ConfigError
from auvtrack.control.laws import SPRWarning
from auvtrack.campaign import aggregate as agg
from auvtrack.campaign import store
from auvtrack.engine.batch import thread_count
from auvtrack.engine import packing
from auvtrack.campaign.chunks import (SIGNALS, choices_of, code_fingerprint, compute_chunk, input_matrix, input_variable,
                     law_fingerprint, results_dataset)
from auvtrack.engine.progress import Progress
from auvtrack.config.spec import METRIC_NAMES, CampaignSpec


@dataclass(frozen=True)
class CampaignResult:
    """What a finished campaign wrote, and how much of it this call computed."""

    out: Path
    results: xr.Dataset
    aggregate: dict
    computed_chunks: int
    reused_chunks: int


CONNECT_TIMEOUT = "10s"  # to reach a Dask scheduler
FASTEST_STEP_S = 1e-7  # below any RK4 step of one run measured here (s): a lower bound
MAX_DAYS = 30          # a campaign estimated to need longer is refused


def check_feasible(spec: CampaignSpec, threads: int) -> None:
    """Refuse, at once, a campaign that cannot finish: more compute than MAX_DAYS even at
    FASTEST_STEP_S a step, or results too large to combine in half this machine's memory."""
    s = spec.base.settings
    seconds = spec.runs * s.n_steps * FASTEST_STEP_S / threads
    n_time = s.n_steps // spec.save_every + 1 if spec.save_every else 0
    per_run = 8 * (len(METRIC_NAMES) + len(spec.uncertain) + 4 + n_time * len(SIGNALS))
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    what = f"{spec.label}: {spec.runs:,} runs"
    if seconds > MAX_DAYS * 86400:
        raise ConfigError(f"{what} of {s.n_steps:,} steps would take at least "
                          f"{seconds / 86400:,.3g} days on {threads} cores (at "
                          f"{FASTEST_STEP_S * 1e9:.0f} ns a step); at most {MAX_DAYS} days: "
                          "use fewer runs (--runs)")
    if spec.runs * per_run > memory / 2:
        raise ConfigError(f"{what} of {per_run:,} bytes of results each would need "
                          f"{spec.runs * per_run / 1e9:,.3g} GB, more than half this "
                          f"machine's {memory / 1e9:.3g} GB to combine them; use fewer runs "
                          "(--runs) or a longer series_interval_T")


def validate_draws(spec: CampaignSpec, block: int = 20000, stream=None,
                   progress: bool | None = None) -> None:
    """Check every run's drawn values: a draw the scenario rules reject (a negative u,
    say) is a spec error, reported before anything is written. A large campaign shows
    a progress bar for it."""
    bar = Progress(spec.runs, f"{spec.name}: checking drawn inputs", stream=stream,
                   live=progress) if spec.runs >= 100_000 else None
    try:
        for s in range(0, spec.runs, block):
            runs = np.arange(s, min(s + block, spec.runs))
            packing.validate(spec, runs, spec.draw(runs))
            if bar is not None:
                bar.advance(runs.size)
    except BaseException:
        if bar is not None:
            bar.abandon()
        raise
    if bar is not None:
        bar.close()


def _load_done(spec: CampaignSpec, out: Path, code: str) -> tuple[list, list]:
    """(finished chunk ranges, chunk ranges to compute), checking the finished ones: a
    chunk that cannot be read, whose content differs from its hash, or computed with
    another version of a user's law (its source edited since) is computed again."""
    done, todo = [], []
    law, law_files = law_fingerprint(spec)
    for start, stop in spec.chunks():
        path = store.chunk_path(out, start, stop)
        if path.exists():
            try:
                ds = store.read_netcdf(path)
            except (OSError, ValueError):
                ds = None
            if ds is not None:
                store.check_chunk(ds, path, spec.hash, code, start, stop)
            other_law = ds is not None and ds.attrs.get("law_fingerprint") != law
            if ds is None or other_law or not store.chunk_intact(path):
                if ds is None:
                    why = "unreadable"
                elif other_law:
                    why = f"computed with another version of the law's source " \
                        f"({', '.join(law_files)})"
                elif store.hash_path(path).exists():
                    why = "changed since it was written (its content hash differs)"
                else:
                    why = "without its content hash (stopped before it was recorded)"
                warnings.warn(f"{path}: {why}, computing it again")
                path.unlink()
                store.hash_path(path).unlink(missing_ok=True)
                todo.append((start, stop))
                continue
            done.append((start, stop))
        else:
            todo.append((start, stop))
    return done, todo


def _in_process(spec: CampaignSpec, todo, workers, on_chunk: Callable) -> None:
    transport = spec.transport()
    for start, stop in todo:
        on_chunk(start, stop, compute_chunk(transport, start, stop, workers))


def _client(scheduler, workers):
    """(client, owned) for an address, ``local`` (a LocalCluster here) or a Client; a
    scheduler that cannot be reached is a one-line ConfigError (nothing written yet)."""
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, False
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        return Client(cluster, set_as_default=False), True
    try:  # not dask's default scheduler: a failed Client would stay behind as that
        return Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False), True
    except Exception as e:  # unreachable, timed out, not an address, not a Dask scheduler
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        if not isinstance(e, (OSError, ValueError, TypeError)):  # it answered, garbled
            reason = f"no Dask scheduler answers there: {type(e).__name__}"
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({reason})") from None


def _close(client) -> None:
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def _on_dask(spec: CampaignSpec, todo, client, task_threads, on_chunk: Callable) -> None:
    from distributed import as_completed

    futures = []
    try:
        transport = spec.transport()
        futures = [client.submit(compute_chunk, transport, start, stop, task_threads,
                                 key=f"auvtrack-{spec.hash}-{start}-{stop}", pure=False)
                   for start, stop in todo]
        ranges = {f.key: r for f, r in zip(futures, todo)}
        for fut in as_completed(futures, loop=client.loop):
            start, stop = ranges[fut.key]
            on_chunk(start, stop, fut.result())
            fut.release()
    finally:
        for f in futures:
            f.cancel()


def run_campaign(spec: CampaignSpec, out: Path, workers: int | None = None,
                 scheduler=None, task_threads: int = 1, progress: bool | None = None,
                 stream=None, units: str | None = None) -> CampaignResult:
    """Compute the missing chunks of ``spec`` into ``out``, then combine and aggregate.

    ``workers``: threads in this process (None: all cores); with ``scheduler`` (an address,
    ``"local"`` or a ``distributed.Client``) the chunks are Dask tasks, each on
    ``task_threads`` threads (``workers`` is then the LocalCluster's process count).
    ``progress``: True/False, or None for a bar only on a terminal (a final line always).
    ``units``: of the final files, "normalized" or "si" (default: the base scenario's
    settings.units); the chunks are normalized either way.

    Nothing is written before the spec, every drawn input, ``out`` and the cluster are
    known good. ``out`` must be new, empty or this campaign's own folder (resumed).
    Raises :class:`store.DiskFull` (one line) when the disk fills up; Ctrl-C stops between
    pieces of work, never in the middle of a write.
    """
    out = io.check_output_dir(out)  # ValueError (one line) before any computing
    io.recover_result_set(out)  # final files a killed run left half swapped: put right
    threads = thread_count(workers) if scheduler is None else max(1, workers or os.cpu_count())
    check_feasible(spec, threads)
    stream = stream if stream is not None else sys.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)  # shown once, for the spec's base
        validate_draws(spec, stream=stream, progress=progress)
    store.check_folder(out, spec.hash)
    code = code_fingerprint()
    client, owned = _client(scheduler, workers) if scheduler is not None else (None, False)
    try:
        with store.disk_full_is_one_line(out), store.locked(out):
            try:
                return _run_locked(spec, out, code, workers, client, task_threads,
                                   progress, stream, units)
            finally:
                store.remove_partials(out)
    finally:
        if owned:
            _close(client)


def _run_locked(spec, out, code, workers, client, task_threads, progress, stream, units):
    store.foreign_chunks(out, spec.hash, code)
    done, todo = _load_done(spec, out, code)
    with store.uninterrupted():
        io.atomic_write_text(out / "spec.json", io.to_json(
            {"spec_hash": spec.hash, "code_fingerprint": code,
             "law_fingerprint": law_fingerprint(spec)[0], "label": spec.label,
             "runs": spec.runs, "chunk_runs": spec.chunk_runs, "spec": spec.data,
             "provenance": provenance(spec.sha256)}))
    computed = {}  # the chunks written here, kept for combining (not read back)
    with Progress(spec.runs, f"{spec.name}", done=sum(b - a for a, b in done),
                  stream=stream, live=progress) as bar:

        def on_chunk(start, stop, ds):
            if ds.attrs.get("code_fingerprint") != code:
                raise ConfigError("a worker runs other auvtrack code (fingerprint "
                                  f"{ds.attrs.get('code_fingerprint')}, here {code})")
            if ds.attrs.get("law_fingerprint") != law_fingerprint(spec)[0]:
                raise ConfigError("a worker runs another version of the law's source "
                                  f"({', '.join(law_fingerprint(spec)[1])})")
            store.write_chunk(store.chunk_path(out, start, stop), ds)
            computed[start, stop] = ds
            bar.advance(stop - start)

        if client is None:
            _in_process(spec, todo, workers, on_chunk)
        else:
            _on_dask(spec, todo, client, task_threads, on_chunk)
    aggregate, results = write_outputs(spec, out, combine(spec, out, computed), units)
    return CampaignResult(out, results, aggregate, len(todo), len(done))


def combine(spec: CampaignSpec, out: Path, computed: dict | None = None) -> xr.Dataset:
    """All chunks as one Dataset (written by :func:`write_outputs`); ``computed``: chunks
    already in memory by (start, stop), the others are read."""
    computed = computed or {}
    return results_dataset(spec, [computed[a, b] if (a, b) in computed else
                                  store.read_netcdf(store.chunk_path(out, a, b))
                                  for a, b in spec.chunks()])


def aggregate_of(ds: xr.Dataset) -> dict:
    """The aggregate statistics of a results Dataset."""
    metrics = {m: ds[m].values for m in METRIC_NAMES}
    names = [str(n) for n in ds["input"].values]
    return agg.aggregate(ds["failed"].values.astype(bool), ds["verdict"].values.astype(str),
                         metrics, input_matrix(ds), names, choices_of(ds), ds["run"].values)


def metric_names(ds: xr.Dataset) -> list[str]:
    """The metric variables of a results Dataset (normalized or SI names), in order."""
    return [n for n, v in ds.data_vars.items() if v.dims == ("run",) and v.dtype.kind == "f"
            and not n.startswith("input_")]


def summary_columns(ds: xr.Dataset) -> dict[str, np.ndarray]:
    """One row per run: index, outcome, inputs (choices as their values), metrics."""
    cols = {"run": ds["run"].values, "failed": ds["failed"].values.astype(bool),
            "verdict": ds["verdict"].values.astype(str)}
    choices = choices_of(ds)
    matrix = input_matrix(ds)
    for j, name in enumerate(str(n) for n in ds["input"].values):
        col = matrix[:, j]
        cols[name] = np.array(choices[name], dtype=object)[col.astype(int)] \
            if name in choices else col
    for m in metric_names(ds):
        cols[m] = ds[m].values
    return cols


def summary_metadata(spec: CampaignSpec, ds: xr.Dataset, columns: dict) -> dict:
    """The sidecar of summary.csv (W3C CSV on the Web metadata): each column's units and
    meaning, and the provenance."""
    attrs = {"run": {"units": "1", "long_name": "run index of the campaign"},
             "failed": {"units": "1", "long_name": ds["failed"].attrs["long_name"]},
             "verdict": {"long_name": ds["verdict"].attrs["long_name"]}}
    choices = choices_of(ds)
    for key in (str(k) for k in ds["input"].values):
        attrs[key] = dict(ds[input_variable(key)].attrs)
        if key in choices:
            attrs[key] = {"long_name": f"drawn {key} (its value)"}
    attrs.update({m: dict(ds[m].attrs) for m in metric_names(ds)})
    cols = [{"name": name, "titles": name, **attrs.get(name, {})} for name in columns]
    return {"url": "summary.csv", "campaign": spec.name, "runs": spec.runs,
            "spec_hash": spec.hash, "note": "an empty cell is a missing value (a metric "
            "without samples, e.g. of a run that failed at once): see the verdict",
            "tableSchema": {"columns": cols}, "provenance": provenance(spec.sha256)}


def write_outputs(spec: CampaignSpec, out: Path, ds: xr.Dataset,
                  units: str | None = None) -> tuple[dict, xr.Dataset]:
    """summary.csv (and its metadata), aggregate.json, figure.png and results.nc in
    ``units`` (default: the base scenario's settings.units), from the normalized ``ds``:
    the five swapped in at once (:func:`store.replace_final_files`), so a folder never
    holds final files of two versions of the campaign side by side, even if the process
    is killed. Returns the aggregate and the Dataset written."""
    from auvtrack.campaign import si
    from auvtrack.plotting.campaign import campaign_figure

    units = units or spec.base.settings.units
    if units == "si":
        stats, failure = si.aggregate(ds, spec, METRIC_NAMES), si.failure_bounds(spec)
        ds = si.results(ds, spec)
    else:
        stats, failure = aggregate_of(ds), dict(spec.failure)
        ds = ds.assign_attrs(units="normalized")
    aggregate = {"campaign": spec.name, "spec_hash": spec.hash, "seed": spec.seed,
                 "units": units, "failure_definition": {"verdict": "not stable", **failure},
                 **stats, "provenance": provenance(spec.sha256)}
    columns = summary_columns(ds)
    files = {"summary.csv": io.csv_text(columns).encode(),
             "summary.csv-metadata.json": io.to_json(summary_metadata(spec, ds, columns)).encode(),
             "aggregate.json": io.to_json(aggregate).encode(),
             "figure.png": campaign_figure(ds, aggregate, spec.base.rudders.limit_deg)}
    with store.uninterrupted():
        store.replace_final_files(out, files, ds)  # the five swapped in at once
    return aggregate, ds


def replay(spec: CampaignSpec, run: int, save_every: int | None = None):
    """Run ``run`` of the campaign again, with its full time series (a ``Result`` whose
    scenario is named "NAME run RUN")."""
    from auvtrack.engine.entry import simulate_batch

    if not 0 <= run < spec.runs:
        raise ConfigError(f"--replay {run}: the campaign has runs 0 .. {spec.runs - 1}")
    sc = dataclasses.replace(spec.scenarios(np.array([run]))[0], name=f"{spec.name} run {run}")
    se = (sc.settings.save_every or 10) if save_every is None else save_every
    return simulate_batch([sc], save_every=se, run_ids=[run]).result(0)


__all__ = ["CampaignResult", "run_campaign", "combine", "replay", "aggregate_of"]
