"""One chunk of a campaign: its runs simulated, stored compactly, and the combined chunks
laid out as a CF-conventional Dataset.

A chunk file holds a few arrays (dimensions run, metric, input, time, signal)::

    status (run) int8               core.STATUS_* of each run
    metrics (run, metric)           every metric of ``metrics_from`` (NaN: no value)
    inputs (run, input)             the values drawn (a choice: the index of its value)
    series (run, time, signal)      saved signals (NaN after a run ended), if saved

and :func:`results_dataset` lays the chunks of a campaign out for users (dimensions run,
input, time)::

    run, input, time              coordinates (time only if series are saved)
    verdict (run) str, status (run) int8 flags, failed (run) bool (stored 0 passed, 1 failed)
    <metric> (run)                one variable per metric of ``metrics_from``
    input_<KEY> (run)             the value drawn for each uncertain input (a choice: the
                                  index of its value, the values in attrs["choices"])
    <signal> (run, time)          saved signals (NaN, the _FillValue, after a run ended)

Every variable has ``long_name``, every numeric one ``units`` (UDUNITS: "1" for the
normalized L, U and T of the seed, "degree" for angles; the long name says which); no CF
standard name applies to a normalized, model-frame quantity. Attributes: format, spec hash,
code fingerprint, law fingerprint (the source of a user's law, :func:`law_fingerprint`),
provenance, run range, seed, campaign name.
:func:`compute_chunk` is what an in-process run and a Dask worker both execute.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import json
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from auvtrack.config import provenance
from auvtrack.core import global_names, sim as core
from auvtrack.engine.loops import choose
from auvtrack.core.reference import N_REF
from auvtrack.engine.simulate import (_REF_SCALE, _STATE_SCALE, REFERENCE_COLUMNS, RUDDER_COLUMNS,
                        STATE_COLUMNS, KernelInputs, PieceSizer, Scenario, Settings,
                        allocate_outputs, allocate_states, metric_table)
from auvtrack.engine import packing
from auvtrack.engine.batch import balanced, group_key, numba_threads
from auvtrack.config.spec import METRIC_NAMES, CampaignSpec, from_transport

FORMAT = "auvtrack-campaign-3"
CONVENTIONS = "CF-1.10"
SIGNALS = ("x_L", "y_L", "psi_deg", "v_U", "r_deg_per_T", "y_d_L", "psi_d_deg", "error_y_L",
           "error_psi_deg", "delta_s_cmd_deg", "delta_b_cmd_deg", "delta_s_deg", "delta_b_deg")
# Modules whose source decides the numbers: chunks computed by other code are not mixed in.
_CODE = ("schema.py", "config/scenarios.py", "config/spec.py", "campaign/chunks.py")
_CODE_FOLDERS = ("core", "model", "control", "engine")  # every module of these, by path


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the simulator's source as this process loaded it (read once, at import):
    equal fingerprints compute equal numbers."""
    return source_fingerprint(Path(__file__).resolve().parent.parent)


def source_fingerprint(root: Path) -> str:
    """Hash of the modules that decide the numbers under the package folder ``root``, each
    with its path: code moved to another module is other code (a campaign begun before
    a move is refused on resume, not mixed)."""
    h = hashlib.sha256()
    folders = sorted(str(p.relative_to(root)) for d in _CODE_FOLDERS
                     for p in (root / d).glob("*.py"))
    for rel in (*folders, *_CODE):
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class Outcome:
    """Where the kernel left stacked runs (in their order)."""

    status: np.ndarray        # (n,) core.STATUS_*
    t_end_T: np.ndarray       # (n,)
    accumulators: np.ndarray  # (n, core.N_METRICS)
    saved: tuple | None       # (x, extra, samples per run) of the saved series, or None
    settings: Settings
    reference: object = None  # the runs' reference (a path's metrics need its geometry)

    def metrics(self) -> np.ndarray:
        """(n, metric) every metric of :data:`METRIC_NAMES` (NaN: no value)."""
        table = metric_table(self.accumulators, self.status, self.t_end_T, self.settings,
                             self.reference)
        return np.column_stack([table[name] for name in METRIC_NAMES]) if self.status.size \
            else np.zeros((0, len(METRIC_NAMES)))


def run_stacked(first: Scenario, k: KernelInputs, save_every: int,
                workers: int | None = None) -> Outcome:
    """The batch kernel over stacked inputs whose runs share ``first``'s kernels and
    settings, as ``BatchSimulation.run`` advances a group: runs in the batch engine's fixed
    shuffled order (load balance), in pieces of about ``PIECE_SECONDS`` (Ctrl-C is
    honoured between them)."""
    (law_class, _), cfg = group_key(first, save_every)
    n = int(k.run_id.size)
    order = np.asarray(balanced(list(range(n))), np.int64)
    k = KernelInputs(*(np.ascontiguousarray(np.asarray(f)[order]) for f in k))
    n_cs = k.cs0.shape[1]
    out = allocate_outputs(n, cfg.n_steps // save_every + 1 if save_every else 0, n_cs)
    st = allocate_states(n, n_cs)
    core.init_batch(k, st, np.arange(n))
    no_hold = np.zeros(n, np.bool_), np.zeros((n, 2))
    scratch = np.empty((n, core.N_SCRATCH))
    loop = choose(law_class, "auto", n * cfg.n_steps)
    with numba_threads(workers) as threads:
        sizer = PieceSizer(work_per_step=n / threads)
        while True:
            rows = np.flatnonzero(st.counters[:, core.C_DONE] == 0)
            if not rows.size:
                break
            run_rows, law = loop.entry("rows", k, cfg, st, out, rows, 1, *no_hold, scratch,
                                       core.NO_TABLE, 0, np.zeros(rows.size, np.bool_))
            sizer.timed(lambda m: core.advance_batch(run_rows, law, k, cfg, st, out, rows, m,
                                                     *no_hold, scratch), sizer.steps)
    back = np.empty(n, np.int64)
    back[order] = np.arange(n)
    saved = (out.x[back], out.extra[back], st.counters[back, core.C_SAVED]) \
        if save_every else None
    return Outcome(st.counters[back, core.C_STATUS].astype(np.int64), st.t_end[back, 0],
                   st.metrics[back], saved, first.settings, first.reference)


def _series(saved, save_every: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(time, (run, time, signal) of :data:`SIGNALS`) in user units, NaN after a run's last
    sample; the arithmetic of ``Result.table``."""
    out_x, out_extra, n_saved = saved
    states = out_x * _STATE_SCALE
    refs = out_extra[..., :N_REF] * _REF_SCALE
    cols = dict(zip(STATE_COLUMNS, np.moveaxis(states, -1, 0)))
    cols.update(zip(REFERENCE_COLUMNS, np.moveaxis(refs, -1, 0)))
    cols["error_y_L"] = states[..., 1] - refs[..., 0]
    cols["error_psi_deg"] = states[..., 2] - refs[..., 3]
    cols.update(zip(RUDDER_COLUMNS, np.moveaxis(out_extra[..., N_REF:], -1, 0)))
    n_time = out_x.shape[1]
    values = np.stack([cols[name] for name in SIGNALS], axis=-1)
    values[np.arange(n_time)[None, :] >= n_saved[:, None]] = np.nan
    return (np.arange(n_time) * save_every) * dt, values


def metric_columns(metrics: tuple[dict, ...]) -> dict[str, np.ndarray]:
    """Each metric of :data:`METRIC_NAMES` as one float array over the runs (NaN where a run
    has no value): the columns of a chunk and of a sweep."""
    return {name: np.array([np.nan if m[name] is None else float(m[name]) for m in metrics])
            for name in METRIC_NAMES}


_T = "T = L/U, the time to travel one vehicle length L at the forward speed U"
_QUANTITY = {
    "x_L": "surge position x", "y_L": "sway position y", "psi_deg": "heading psi",
    "v_U": "sway velocity v", "r_deg_per_T": "yaw rate r", "y_d_L": "desired sway position",
    "psi_d_deg": "desired heading", "error_y_L": "sway tracking error y - y_d",
    "error_psi_deg": "heading tracking error psi - psi_d",
    "delta_s_cmd_deg": "stern rudder command", "delta_b_cmd_deg": "bow rudder command",
    "delta_s_deg": "stern rudder angle", "delta_b_deg": "bow rudder angle",
    "t_end_T": "end of the run (t_final, or the time of failure)",
    "samples": "number of samples in the metrics",
    "saturated_fraction": "fraction of samples with a saturated rudder",
    "max_abs_rudder_cmd_deg": "largest rudder command magnitude",
}
_WORDS = {"rms": "RMS", "max": "maximum", "min": "minimum", "tail": "tail-window",
          "error": "tracking error", "y": "in sway y", "psi": "in heading psi",
          "delta": "", "s": "stern rudder", "b": "bow rudder", "cmd": "command", "abs": "|.|"}


def cf_units(name: str) -> tuple[str, str]:
    """(UDUNITS units, how the long name states the normalized unit) for a name whose
    suffix gives its unit (``_L``, ``_U``, ``_T``, ``_deg``, ``_deg_per_T``)."""
    if name.endswith("_deg_per_T"):
        return "degree", f"degrees per T ({_T}; normalized time is dimensionless)"
    if name.endswith("_deg"):
        return "degree", "degrees"
    for suffix, unit in (("_L", "vehicle lengths L (dimensionless)"),
                         ("_U", "forward speeds U (dimensionless)"), ("_T", _T)):
        if name.endswith(suffix):
            return "1", unit
    return "1", "dimensionless"


def _long_name(name: str, unit: str | None = None) -> str:
    """Long name of a normalized ``name``, its unit stated as ``unit`` (default: the
    normalized unit)."""
    base = _QUANTITY.get(name)
    if base is None:
        words = [w for w in name.split("_") if w not in ("L", "deg", "T", "U")]
        base = " ".join(filter(None, (_WORDS.get(w, w) for w in words)))
    unit = cf_units(name)[1] if unit is None else unit
    return f"{base}, in {unit}" if unit != "dimensionless" else base


def cf_attrs(name: str) -> dict:
    units, _ = cf_units(name)
    return {"units": units, "long_name": _long_name(name)}


def input_attrs(u) -> dict:
    """units and long name of an uncertain input's drawn values."""
    if u.categorical:
        return {"units": "1", "long_name": f"drawn {u.key}: index into its values "
                f"{', '.join(str(v) for v in u.dist.values)}"}
    last = u.paths[0].rsplit(".", 1)[-1]
    if last in ("t_start", "t_end"):
        return {"units": "1", "long_name": f"drawn {u.key}, in {_T}"}
    if last == "u":
        return {"units": "1", "long_name": f"drawn {u.key} (truth forward speed), in the "
                "design forward speed U (dimensionless)"}
    units, unit = cf_units(last) if last.endswith("_deg") or last.endswith("_deg_per_T") \
        else ("1", "the quantity's normalized unit (dimensionless)")
    return {"units": units, "long_name": f"drawn {u.key}, in {unit}"}


def input_variable(key: str) -> str:
    return f"input_{key}"


def _attrs(spec: CampaignSpec, start: int, stop: int) -> dict:
    return {
        "Conventions": CONVENTIONS,
        "title": f"auvtrack Monte Carlo campaign {spec.name}",
        "comment": "Normalized units of the seed: lengths in L, speeds in U, time in T = L/U "
                   "(units \"1\"), angles in degrees. Missing values (a series after its run "
                   "ended, a metric without samples) are NaN, the variables' _FillValue.",
        "format": FORMAT, "campaign": spec.name, "spec_hash": spec.hash,
        "code_fingerprint": code_fingerprint(), "law_fingerprint": law_fingerprint(spec)[0],
        "law_sources": json.dumps(law_fingerprint(spec)[1]), "seed": spec.seed,
        "run_start": start,
        "run_stop": stop, "dt_T": spec.base.settings.dt, "t_final_T": spec.base.settings.t_final,
        "failure": json.dumps(dict(spec.failure)),
        "choices": json.dumps({u.key: [str(v) for v in u.dist.values]
                               for u in spec.uncertain if u.categorical}),
        **provenance.provenance(spec.sha256),
    }


def chunk_dataset(spec: CampaignSpec, start: int, stop: int, inputs: dict,
                  outcome: Outcome) -> xr.Dataset:
    """The compact Dataset (a chunk file's content) of runs [start, stop) from their inputs
    and kernel outcome: a few arrays, whatever the number of metrics and signals."""
    runs = np.arange(start, stop, dtype=np.int64)
    drawn = np.column_stack([np.asarray(inputs[u.key], float) for u in spec.uncertain]) \
        if spec.uncertain else np.zeros((runs.size, 0))
    data = {"status": ("run", outcome.status.astype(np.int8)),
            "metrics": (("run", "metric"), outcome.metrics()),
            "inputs": (("run", "input"), drawn)}
    coords = {"run": ("run", runs), "metric": ("metric", np.array(METRIC_NAMES, dtype=str)),
              "input": ("input", np.array(spec.input_names, dtype=str))}
    if spec.save_every:
        time, values = _series(outcome.saved, spec.save_every, spec.base.settings.dt)
        coords["time"] = ("time", time)
        coords["signal"] = ("signal", np.array(SIGNALS, dtype=str))
        data["series"] = (("run", "time", "signal"), values)
    return xr.Dataset(data, coords=coords, attrs=_attrs(spec, start, stop))


def _common_attrs(parts: list[xr.Dataset]) -> dict:
    """Every attribute of the parts but those whose values differ between them."""
    out, dropped = {}, set()
    for p in parts:
        for k, v in p.attrs.items():
            if k in dropped:
                continue
            if k in out and not np.array_equal(np.asarray(out[k]), np.asarray(v)):
                del out[k]
                dropped.add(k)
            elif k not in out:
                out[k] = v
    return out


def results_dataset(spec: CampaignSpec, parts: list[xr.Dataset]) -> xr.Dataset:
    """The CF layout (see the module docstring) of the compact chunks ``parts`` of a
    campaign, in run order: one variable per metric, per drawn input and per signal."""
    def stacked(name):
        return np.concatenate([p[name].values for p in parts])

    runs = stacked("run")
    status = stacked("status")
    matrix = stacked("metrics")
    drawn = stacked("inputs")
    metric_names = [str(n) for n in parts[0]["metric"].values]
    columns = {name: matrix[:, metric_names.index(name)] for name in METRIC_NAMES}
    verdicts = np.array(core.STATUS_NAMES, dtype=str)[status.astype(np.int64)]
    flags = " ".join(s.replace("-", "_") for s in core.STATUS_NAMES)
    data = {
        "verdict": ("run", verdicts,
                    {"long_name": f"verdict of the run ({', '.join(core.STATUS_NAMES)})"}),
        "status": ("run", status.astype(np.int8),
                   {"long_name": "outcome of the run", "flag_values":
                    np.arange(len(core.STATUS_NAMES), dtype=np.int8), "flag_meanings": flags}),
        "failed": ("run", spec.is_failure(verdicts, columns),
                   {"long_name": "failure: a verdict other than stable, or a metric above its "
                    "[failure] bound", "flag_values": np.array([0, 1], np.int8),
                    "flag_meanings": "passed failed"}),
        **{name: ("run", col, cf_attrs(name)) for name, col in columns.items()},
        **{input_variable(u.key): ("run", drawn[:, j], input_attrs(u))
           for j, u in enumerate(spec.uncertain)},
    }
    coords = {"run": ("run", runs, {"long_name": "run index of the campaign", "units": "1"}),
              "input": ("input", np.array(spec.input_names, dtype=str),
                        {"long_name": "uncertain input (key of the spec's [uncertain] table)"})}
    if "series" in parts[0]:
        series = stacked("series")
        coords["time"] = ("time", parts[0]["time"].values, {"units": "1", "axis": "T",
                                                            "long_name": f"time t, in {_T}"})
        for j, name in enumerate(SIGNALS):
            data[name] = (("run", "time"), series[..., j], cf_attrs(name))
    attrs = _common_attrs(parts)
    attrs.pop("run_start", None)
    attrs.pop("run_stop", None)
    attrs["runs"] = spec.runs
    return xr.Dataset(data, coords=coords, attrs=attrs)


def choices_of(ds: xr.Dataset) -> dict[str, list[str]]:
    """The labels of each choice input of a results Dataset (its ``choices`` attribute)."""
    return json.loads(ds.attrs.get("choices", "{}"))


def input_matrix(ds: xr.Dataset) -> np.ndarray:
    """(run, input) drawn values, in the order of the ``input`` coordinate."""
    names = [str(n) for n in ds["input"].values]
    if not names:
        return np.zeros((ds.sizes["run"], 0))
    return np.column_stack([ds[input_variable(k)].values for k in names])


code_fingerprint()


# --- the user's law: its source is part of what decides the numbers ---------------------

_PACKAGE_ROOT = Path(__file__).resolve().parent.parent
_INSTALLED = tuple({Path(p).resolve() for k, p in sysconfig.get_paths().items()
                    if k in ("stdlib", "platstdlib", "purelib", "platlib")})


def _law_dirs(controller_type: type) -> tuple[Path, ...]:
    """Where a law's own source may be: anywhere but auvtrack, the standard library and
    installed packages — except the law's own package (or module), wherever it is
    installed."""
    top = sys.modules.get(controller_type.__module__.split(".")[0])
    file = getattr(top, "__file__", None)
    if not file:
        return ()
    path = Path(file).resolve()
    return (path.parent if getattr(top, "__path__", None) else path,)


def _is_law_file(path: Path, own: tuple[Path, ...]) -> bool:
    if _PACKAGE_ROOT in path.parents or not path.is_file():
        return False
    if any(d == path or d in path.parents for d in own):
        return True
    return not any(d in path.parents for d in _INSTALLED)


def _code_files(fn, own, seen: set, files: set) -> None:
    """Source files of the Python function ``fn`` (or the compiled function wrapping it) and
    of the compiled or plain functions it calls by name (``helper(...)``,
    ``module.helper(...)``), recursively, as far as they are the law's (:func:`_is_law_file`)."""
    fn = getattr(fn, "__func__", fn)  # staticmethod, classmethod
    fn = getattr(fn, "py_func", fn)   # a compiled function
    code = getattr(fn, "__code__", None)
    if code is None or id(fn) in seen:
        return
    seen.add(id(fn))
    path = Path(code.co_filename).resolve()
    if not _is_law_file(path, own):
        return
    files.add(path)
    names = global_names(code)  # used by the function and by the functions nested in it
    scope = getattr(fn, "__globals__", {})
    for name in names:
        obj = scope.get(name)
        if inspect.ismodule(obj):
            for attr in names:
                _code_files(getattr(obj, attr, None), own, seen, files)
        elif obj is not None:
            _code_files(obj, own, seen, files)


def law_files(controller_type: type) -> tuple[Path, ...]:
    """The files holding a law's own source: the modules of its class (and of its base
    classes), of its methods and compiled functions and of the helpers they call, outside
    auvtrack (whose source :func:`code_fingerprint` covers), the standard library and
    installed packages other than the law's own. Empty for a built-in law."""
    own = _law_dirs(controller_type)
    files: set = set()
    seen: set = set()
    for cls in controller_type.__mro__:
        try:
            path = Path(inspect.getsourcefile(cls) or "").resolve()
        except TypeError:  # a built-in type (object)
            continue
        if _is_law_file(path, own):
            files.add(path)
        for member in vars(cls).values():
            _code_files(member, own, seen, files)
    for k in getattr(controller_type, "kernels", ()):
        _code_files(k, own, seen, files)
    return tuple(sorted(files))


@functools.lru_cache(maxsize=64)
def _law_fingerprint(controller_type: type) -> tuple[str, tuple[str, ...]]:
    files = law_files(controller_type)
    if not files:
        return "built-in", ()
    h = hashlib.sha256()
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16], tuple(p.name for p in files)


def law_fingerprint(spec: CampaignSpec) -> tuple[str, tuple[str, ...]]:
    """(hash, file names) of the source of the campaign's law as this process loaded it
    (read once per law class): a user's law edited since a chunk was computed gives
    another hash, and the chunk is computed again. ``"built-in"`` for auvtrack's laws."""
    return _law_fingerprint(type(spec.base.controller))


def compute_chunk(transport: dict, start: int, stop: int, threads: int | None = None) -> xr.Dataset:
    """Simulate runs [start, stop) of a campaign (the spec as sent by ``transport()``)."""
    spec = from_transport(transport)
    runs = np.arange(start, stop, dtype=np.int64)
    inputs = spec.draw(runs)
    k, _ = packing.stacked_inputs(spec, runs, inputs)
    outcome = run_stacked(spec.base, k, spec.save_every, threads)
    return chunk_dataset(spec, start, stop, inputs, outcome)
