"""Robustness at scale: batched simulation, Monte Carlo campaigns and stability maps.

* :func:`simulate_batch`: many scenarios in one call, over all cores;
* :func:`load_spec`, :func:`run_campaign`: resumable Monte Carlo campaigns, in process
  or on a Dask cluster, with identical results;
* :func:`sweep`: stability and performance maps over one or two quantities.
"""
import importlib

_WHERE = {"BatchResult": "batch", "simulate_batch": "batch", "CampaignResult": "run",
          "replay": "run", "run_campaign": "run", "CampaignSpec": "spec", "load_spec": "spec",
          "parse_axis": "sweep", "sweep": "sweep"}
__all__ = list(_WHERE)


def __getattr__(name):  # imported on first use: the CLI starts without xarray and scipy.stats
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
