"""Run the parts of the reproduction, render the report, write everything at the end.

Nothing heavy is imported here at load time: the command line takes the part names from
:data:`PARTS`, and a part's module is imported only when it runs.
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path

from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.report import Bullets, Paragraph, Table

TITLE = "auvtrack: reproduction of the seed chapter's simulations (§4)"

# Part name -> module with ``run(options, progress) -> Section``, in report order; the
# options of a part are the field of the same name of ``ReproduceOptions``.
PARTS = {"table1": "table1_report", "table2": "table2_report",
         "saturation": "saturation_report", "figures": "figures_report",
         "comparison": "comparison_report", "baselines": "baselines_report",
         "beyond": "beyond_report"}
REPORT_FILES = ("report.html", "report.md")

# The built-in scenarios whose laws each part runs: they and the loops are compiled first
# (auvtrack.engine.precompile). A law missing here still compiles when a run needs it.
_SEED_LAWS = ("seed-ct", "seed-sliding", "seed-adaptive")
PART_LAWS = {"table1": ("seed-ct",), "table2": ("seed-ct",), "saturation": ("seed-ct",),
             "figures": _SEED_LAWS, "comparison": _SEED_LAWS,
             "baselines": _SEED_LAWS + ("baseline-lqr", "baseline-pid"),
             "beyond": _SEED_LAWS}


def owned_by_a_reproduction(folder: Path):
    """name -> whether a file of that name in ``folder`` belongs to a previous reproduction
    (its report and the CSV/PNG files beside it), so that the folder may be replaced whole."""
    has_report = (Path(folder) / "report.html").is_file()
    return lambda name: name in REPORT_FILES or (has_report and name.endswith((".csv", ".png")))


def run_part(name: str, options, progress: Parts):
    module = importlib.import_module(f"{__package__}.{PARTS[name]}")
    return module.run(getattr(options, name), progress)


def compile_kernels(parts, progress: Parts = QUIET) -> None:
    """Compile (or load from the disk cache) the kernels of the laws ``parts`` run."""
    from auvtrack.engine.precompile import precompile
    from auvtrack.reproduce.runs import builtin

    names = list(dict.fromkeys(n for p in parts for n in PART_LAWS[p]))
    t0 = time.perf_counter()
    progress.note(f"kernels: {', '.join(names)} (compiled if not in the disk cache)")
    precompile([builtin(name) for name in names])
    progress.note(f"kernels: ready in {time.perf_counter() - t0:.1f} s")


def compute(options, only=None, progress: Parts = QUIET) -> list:
    """The kernels, the model section, then each selected part in report order."""
    from auvtrack.reproduce.model_report import section

    parts = [n for n in PARTS if only is None or n in only]
    compile_kernels(parts, progress)
    return [section()] + [run_part(n, options, progress) for n in parts]


def intro(sections, elapsed_s: float) -> tuple:
    return (
        Paragraph("Each section below puts one of the seed's simulation results beside the "
                  "number auvtrack computes for it. Every number here comes from the runs of "
                  "this reproduction; the data behind each table and figure is in the CSV "
                  "files beside this report. Rudder angles are in degrees, the unit in which "
                  "they enter Eqs. (21)-(22) (the Table 2 section shows why: in radians no "
                  "trajectory would avoid saturation). Time in T = L/U, lengths in L."),
        Paragraph(f"Parts: {', '.join(s.key for s in sections if s.key in PARTS)}; computed in "
                  f"{elapsed_s:.1f} s."),
    )


def closing(sections, provenance: dict) -> tuple:
    """The list of files and where the numbers came from (the end of the report)."""
    files = sorted({f for s in sections for f in s.all_files()} | set(REPORT_FILES))
    return (
        Bullets(tuple(f"`{f}`" for f in files)),
        Table(("provenance", "value"), tuple((k, str(v)) for k, v in provenance.items()),
              "Versions and the hash of the options this report was computed with"),
    )


def options_provenance(options) -> dict:
    from auvtrack.config.provenance import content_hash, provenance

    return provenance(content_hash(repr(options)))


def render(sections, elapsed_s: float, options=None) -> dict[str, bytes]:
    """All output files: report.md, report.html and each section's CSV/PNG files."""
    from auvtrack.reproduce.options import ReproduceOptions
    from auvtrack.reproduce.report import render_html, render_markdown

    files = {}
    for s in sections:
        files.update(s.all_files())
    head = intro(sections, elapsed_s)
    tail = closing(sections, options_provenance(options or ReproduceOptions()))
    files["report.md"] = render_markdown(TITLE, head, sections, tail).encode()
    files["report.html"] = render_html(TITLE, head, sections, tail).encode()
    return files


def reproduce(out: Path | None, only=None, options=None,
              progress: Parts = QUIET) -> dict[str, bytes]:
    """Compute the selected parts, then make the files the whole content of ``out`` (if
    given; checked first: ``ValueError`` if it cannot be a directory). Interrupted, it
    leaves ``out`` as it was."""
    from auvtrack.config import files as io
    from auvtrack.reproduce.options import ReproduceOptions

    if out is not None:
        io.check_output_dir(out)
    options = options or ReproduceOptions()
    t0 = time.perf_counter()
    sections = compute(options, only, progress)
    files = render(sections, time.perf_counter() - t0, options)
    if out is not None:
        io.replace_result_set(out, files)
    return files
