"""auvtrack: nonlinear tracking control of an AUV in the horizontal plane.

The public API, by what it is for (each name is imported on first use, so that
``import auvtrack`` loads nothing heavy and compiles nothing)::

    from auvtrack import load_scenario, simulate
    result = simulate(load_scenario("seed-ct"))

The package's folders, lowest first (a folder imports only from those below it)::

    core/        compiled kernels on floats (numba): plant, laws, guidance, RK4 loop
    schema.py    frozen dataclasses from TOML tables, every input checked in one line
    model/       vehicle, rudders, currents, disturbances, references, units, keys
    control/     the law contract and registry, the seed's laws, baselines, guidance
    engine/      simulate, the batch engine, plain-Python and NMPC loops, precompile
    config/      scenario and spec files, output files, provenance
    plotting/    figures and animations
    campaign/ feasibility/ maneuvers/ envs/ interop/ identify/   studies, independent of each
                 other
    reproduce/   the seed chapter's reproduction (uses the studies)
    cli/         the ``auvtrack`` command, one module per command
    data/        the shipped scenarios, specs, vehicles and environment tasks
"""
from auvtrack._version import __version__

_API = {
    # scenarios and runs
    "Scenario": "auvtrack.engine.simulate",
    "Settings": "auvtrack.engine.simulate",
    "Initial": "auvtrack.engine.simulate",
    "Result": "auvtrack.engine.simulate",
    "Simulation": "auvtrack.engine.simulate",
    "simulate": "auvtrack.engine.entry",
    "simulate_batch": "auvtrack.engine.entry",
    "BatchSimulation": "auvtrack.engine.batch",
    "simulate_python": "auvtrack.engine.entry",
    "load_scenario": "auvtrack.config.scenarios",
    # the model
    "Vehicle": "auvtrack.model.vehicle",
    "Coefficients": "auvtrack.model.vehicle",
    "load_vehicle": "auvtrack.model.vehicle",
    "SumOfSines": "auvtrack.model.references",
    # laws
    "Controller": "auvtrack.control.contract",
    "Kernels": "auvtrack.control.contract",
    "kernel": "auvtrack.control.contract",
    "check_law": "auvtrack.control.contract",
    "Measurement": "auvtrack.control.contract",
    "ReferenceSample": "auvtrack.control.contract",
    "ComputedTorque": "auvtrack.control.laws",
    "AdaptiveComputedTorque": "auvtrack.control.laws",
    "SlidingMode": "auvtrack.control.laws",
    # campaigns
    "CampaignSpec": "auvtrack.config.spec",
    "load_spec": "auvtrack.config.spec",
    "run_campaign": "auvtrack.campaign.run",
    # identification from trial logs
    "identify_vehicle": "auvtrack.identify.fit",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'auvtrack' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
