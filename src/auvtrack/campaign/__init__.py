"""Robustness at scale: Monte Carlo campaigns and stability maps, on the batch engine
(:func:`auvtrack.engine.batch.simulate_batch`).

* :func:`run_campaign` of a spec (:func:`auvtrack.config.spec.load_spec`): resumable Monte
  Carlo campaigns, in process or on a Dask cluster, with identical results;
* :func:`sweep`: stability and performance maps over one or two quantities.
"""
import importlib

_WHERE = {"CampaignResult": "run", "replay": "run", "run_campaign": "run",
          "parse_axis": "sweep", "sweep": "sweep"}
__all__ = list(_WHERE)


def __getattr__(name):  # imported on first use: the CLI starts without xarray and scipy.stats
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
