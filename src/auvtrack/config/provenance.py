"""Where an output came from: versions, the noise stream, and a hash of what was run."""
from __future__ import annotations

import hashlib
import platform

import numba

from auvtrack._version import __version__
from auvtrack.core.rng import NOISE_STREAM_VERSION


def content_hash(text: str | bytes) -> str:
    """sha256 of a scenario's or spec's canonical text (hex)."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    return hashlib.sha256(data).hexdigest()


def provenance(input_hash: str | None = None) -> dict:
    """The record every output carries (metrics.json, NetCDF attributes, the report)."""
    out = {"auvtrack_version": __version__, "numba_version": numba.__version__,
           "python_version": platform.python_version(),
           "noise_stream_version": NOISE_STREAM_VERSION}
    if input_hash is not None:
        out["input_sha256"] = input_hash
    return out
