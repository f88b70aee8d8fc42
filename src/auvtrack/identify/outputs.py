"""What ``auvtrack identify`` writes: the identified vehicle file, identification.json and a
Monte Carlo spec drawing the identified derivatives around their estimates."""
from __future__ import annotations

import dataclasses
import math

from auvtrack.config import files as io
from auvtrack.identify.fit import METHOD, IdentificationResult
from auvtrack.model.vehicle import COEFFICIENT_NAMES, library_names

RESULT_FILES = ("vehicle.toml", "identification.json", "montecarlo-identified.toml",
                "figure.png")


def _base_reference(result: IdentificationResult, base_source: str | None) -> str:
    """How a file written elsewhere names the base vehicle: its library name, else the
    absolute path of its file."""
    if base_source is None or base_source in library_names():
        return base_source or result.base.name
    from pathlib import Path

    return str(Path(base_source).absolute())


def vehicle_toml(result: IdentificationResult, base_source: str | None = None) -> str:
    """A vehicle file (``--vehicle FILE.toml``, ``vehicle = "FILE.toml"`` in a scenario) with
    the estimates and an ``[identified_from]`` provenance block."""
    v = result.vehicle
    c = v.coefficients
    lines = [f"name = {io.toml_value(v.name, infinite=False)}",
             f"description = {io.toml_value(f'{result.base.name} with ' + ', '.join(result.identified) + ' identified from ' + ', '.join(e.log.name for e in result.experiments) if result.identified else f'{result.base.name}: nothing identified from the logs', infinite=False)}",
             f"source = {io.toml_value('auvtrack identify (grey-box output error) on the logs in [identified_from]; every other number as in ' + result.base.name + ': ' + result.base.source, infinite=False)}",
             f"rudder_unit = {io.toml_value(c.rudder_unit, infinite=False)}",
             f"rudders = {io.toml_value(v.rudders, infinite=False)}",
             f"length_m = {io.toml_value(float(v.length_m), infinite=False)}",
             f"speed_m_per_s = {io.toml_value(float(v.speed_m_per_s), infinite=False)}", "", "[coefficients]"]
    for n in COEFFICIENT_NAMES:
        value = float(getattr(c, n))
        note = ""
        if n in result.free:
            se = result.standard_errors[n]
            note = (f"  # identified, standard error {se:.3g}" if se is not None
                    else f"  # free but not identified ({result.reasons.get(n, '')}): "
                         f"{result.base.name}'s value")
        lines.append(f"{n} = {io.toml_value(value, infinite=False)}{note}")
    lines += ["", "[drag]"]
    for f in dataclasses.fields(v.drag):
        value = getattr(v.drag, f.name)
        lines.append(f"{f.name} = {io.toml_value(list(value) if isinstance(value, tuple) else value, infinite=False)}")
    lines += ["", "[actuators]"]  # the base's rudder limit and servo (limit_deg may be inf)
    for f in dataclasses.fields(v.actuators):
        value = float(getattr(v.actuators, f.name))
        lines.append(f"{f.name} = {'inf' if value == math.inf else io.toml_value(value, infinite=False)}")
    lines += ["", "[identified_from]",
              f"method = {io.toml_value(METHOD, infinite=False)}",
              f"date = {io.toml_value(result.date, infinite=False)}",
              f"base_vehicle = {io.toml_value(_base_reference(result, base_source), infinite=False)}",
              f"free = {io.toml_value(list(result.free), infinite=False)}",
              f"identified = {io.toml_value(list(result.identified), infinite=False)}",
              "logs = [" + ", ".join(io.toml_value({"file": e.log.name, "sha256": e.log.sha256}, infinite=False)
                                     for e in result.experiments) + "]", ""]
    return "\n".join(lines)


def identification_json(result: IdentificationResult) -> str:
    from auvtrack.config.files import to_json

    return to_json(result.record())


def montecarlo_toml(result: IdentificationResult, base_source: str | None = None,
                    runs: int = 1000, seed: int = 1) -> str:
    """A campaign spec (``auvtrack montecarlo``): a computed-torque law designed on the
    identified model (a heading law for a single-rudder vehicle) flying a gentle track, the
    truth drawing the identified derivatives together from a multivariate normal of their
    estimates and covariance (correlated draws, as the fit's uncertainty is)."""
    v = result.vehicle
    c = v.coefficients
    coefficients = {n: float(getattr(c, n)) for n in COEFFICIENT_NAMES
                    if n[0] in "YN" and getattr(c, n) != getattr(result.base.coefficients, n)}
    base_ref = _base_reference(result, base_source)
    two = v.rudders == "stern and bow"
    lines = [f"name = {io.toml_value(v.name + '-montecarlo', infinite=False)}",
             f"description = {io.toml_value('the identified derivatives of ' + v.name + ' drawn together from their estimates and covariance, under a law designed on the identified model', infinite=False)}",
             f"runs = {runs}", f"seed = {seed}", "chunk_runs = 250", "series_interval_T = 0.5",
             "", "[scenario]", f"name = {io.toml_value(v.name, infinite=False)}", "",
             "[scenario.vehicle]  # the base vehicle with the identified derivatives",
             f"base = {io.toml_value(base_ref, infinite=False)}",
             f"coefficients = {io.toml_value(coefficients, infinite=False)}", "", "[scenario.controller]"]
    if two:
        lines += ['kind = "computed_torque"', "lambda = [2.0, 2.0]",
                  f"design = {io.toml_value(coefficients, infinite=False)}  # designed on the identified model",
                  "", "[scenario.reference]", 'kind = "sines"',
                  "y = [{ amplitude = 1.0, omega = 0.1 }]",
                  "psi = [{ amplitude_rad = 0.1, omega = 0.1, phase_deg = 90.0 }]",
                  "", "[scenario.initial]", "y = 0.0", "psi_deg = 5.729577951308232"]
    else:
        lines += ['kind = "heading_computed_torque"', "lambda = 2.0",
                  f"design = {io.toml_value(coefficients, infinite=False)}  # designed on the identified model",
                  "", "[scenario.reference]", 'kind = "sines"',
                  "psi = [{ amplitude_rad = 0.2, omega = 0.1 }]",
                  "", "[scenario.initial]", "psi_deg = 0.0"]
    lines += ["", "[scenario.rudders]", "limit_deg = 30.0", "", "[scenario.settings]",
              "dt = 0.001", "t_final = 60", "", "[failure]", "tail_max_error_psi_deg = 30.0"]
    if two:
        lines.append("tail_max_error_y_L = 0.5")
    names = result.correlation_names  # the identified derivatives, the covariance's order
    if names:
        cov = 0.5 * (result.covariance + result.covariance.T)  # symmetric to the last digit
        lines += ["", ("[uncertain.identified]  # the estimates and their covariance "
                       "(identification.json), correlated draws"),
                  'dist = "mvnormal"',
                  f"keys = {io.toml_value([f'coefficients.{n}' for n in names], infinite=False)}",
                  f"mean = {io.toml_value([float(result.estimates[n]) for n in names], infinite=False)}",
                  "cov = [" + ",\n       ".join(io.toml_value([float(x) for x in row], infinite=False)
                                                for row in cov) + "]"]
    return "\n".join(lines) + "\n"
