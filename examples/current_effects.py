"""What a constant cross current does to each law, under each navigation option.

Prints the Markdown table of the docs' page "Currents and relative velocity" (a test checks
that docs/explanation/currents.md holds this script's output):

    PYTHONPATH=src python examples/current_effects.py

Each row is one law on one vehicle and reference; the columns are still water, a current
toward 90° (across the track) with the sway velocity measured through the water, and the
same current with the sway velocity measured over ground. Each cell: tail RMS errors in y
and ψ (the last quarter of the run) and the largest rudder command.
"""
from __future__ import annotations

import dataclasses
import warnings

from auvtrack import load_spec
from auvtrack.control.laws import SPRWarning
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate

ROUND_OFF = 1e-9  # below this, an error is round-off: printed as such, not as digits


def rows():
    """(label, scenario, current speed U) of each row."""
    out = [(f"{law}, `seed` (`{name}`)", load_scenario(name), 0.2)
           for law, name in (("computed torque", "seed-ct"), ("adaptive", "seed-adaptive"),
                             ("sliding", "seed-sliding"))]
    for law in ("computed-torque", "adaptive", "sliding"):
        base = load_spec(f"montecarlo-physical-{law}").base
        out.append((f"{law.replace('-', ' ')}, `seed-physical`", dataclasses.replace(
            base, disturbances=()), 0.02))
    return out


def cell(scenario) -> str:
    m = simulate(scenario).metrics
    if m["verdict"] != "stable":
        return f"{m['verdict']} at {m['t_end_T']:.3g} T"

    def err(x, unit):
        return f"< 1e-9{unit}" if x < ROUND_OFF else f"{x:.2g}{unit}"
    return (f"{err(m['tail_rms_error_y_L'], ' L')}, {err(m['tail_rms_error_psi_deg'], '°')}; "
            f"{m['max_abs_rudder_cmd_deg']:.2g}°")


def table() -> str:
    lines = ["| law, vehicle (reference), cross current | still water | current, water v "
             "| current, ground v |", "| --- | --- | --- | --- |"]
    for label, sc, speed in rows():
        cells = [cell(sc)]
        for velocity in ("water", "ground"):
            current = dataclasses.replace(sc.current, speed_U=speed, direction_deg=90.0,
                                          velocity=velocity)
            cells.append(cell(dataclasses.replace(sc, current=current)))
        lines.append(f"| {label}, {speed:g} U | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    warnings.simplefilter("ignore", SPRWarning)  # the seed's adaptive gains: said in its docs
    print(table())
