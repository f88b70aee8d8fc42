"""Report section for Figs. 2-4."""
from __future__ import annotations

from auvtrack.reproduce.figures import FIGURES, FigureOptions, figure_data, figure_runs, plot_figure
from auvtrack.engine.progress import Parts
from auvtrack.reproduce.report import Assumption, Figure, Finding, Paragraph, Section, Table, fmt


def runs_table(rows) -> Table:
    return Table(("figure", "run", "verdict", "RMS ỹ [L]", "tail RMS ỹ [L]", "RMS ψ̃ [deg]",
                  "δb range [deg]"), tuple(rows), "The runs behind Figs. 2-4")


def run_rows(number: int, results: dict) -> list[tuple]:
    out = []
    for name, res in results.items():
        m = res.metrics
        out.append((f"Fig. {number}", name, m["verdict"], fmt(m["rms_error_y_L"], 3),
                    fmt(m["tail_rms_error_y_L"], 3), fmt(m["rms_error_psi_deg"], 3),
                    f"{m['delta_b_cmd_min_deg']:.0f} … {m['delta_b_cmd_max_deg']:.0f}"))
    return out


def run(opts: FigureOptions, progress: Parts) -> Section:
    progress.begin("figures", sum(1 + len(s.fractions) + 2 for s in FIGURES))
    blocks, files, rows, bases, found = [], {}, [], {}, []
    for spec in FIGURES:
        dist, var, basis = figure_runs(spec, opts.reading, progress)
        verdicts = {name: res.verdict for name, res in {**dist, **var}.items()}
        found.append(Finding(
            f"Fig. {spec.number}: {spec.kind.replace('_', ' ')} under "
            + ", ".join(verdicts), "every run shown tracks (stable)",
            ", ".join(f"{v}" for v in verdicts.values()),
            "match" if all(v == "stable" for v in verdicts.values()) else "differs"))
        bases[spec.number] = basis
        csv_name = f"fig{spec.number}.csv"
        files[csv_name] = figure_data(dist, var).encode()
        blocks.append(Figure(f"fig{spec.number}.png", plot_figure(spec, dist, var),
                             f"Fig. {spec.number}: {spec.kind.replace('_', ' ')} — (a) "
                             f"{'δb' if spec.panel_a == 'delta_b' else 'ψ̃'} and (b) ỹ under "
                             "the disturbance, (c) δb and (d) ỹ under 10 % and 50 % parameter "
                             "variation", csv_name))
        rows += run_rows(spec.number, {**dist, **var})
    progress.end()
    blocks.insert(0, Paragraph(
        "Each controller in its seed scenario (built-ins seed-ct, seed-adaptive, seed-sliding "
        f"and their -var10/-var50 variants) with the primary disturbance reading "
        f"({opts.reading.label}); 'maximum input value' = "
        + ", ".join(f"{b:.2f}° (Fig. {n})" for n, b in bases.items()) + "."))
    blocks.append(runs_table(rows))
    assumptions = (
        Assumption("Figs. 2-4: disturbance sizes shown", "Fig. 2: 10 %; Fig. 3: 20 %; Fig. 4: "
                   "10 % and 20 %", "§4.1 shows only 10 % for computed torque, §4.2 the 20 % "
                   "case; §4.3 does not say"),
        Assumption("Figs. 2-4: parameter variation", "every hydrodynamic derivative (Y_*, N_*) "
                   "varies as p(1 + a sin 0.5t), in phase, plant only", "§4 says 'the "
                   "parameter p' without naming which"),
    )
    return Section("figures", "Figs. 2-4 — the three controllers",
                   tuple(blocks), assumptions, files, tuple(found))
