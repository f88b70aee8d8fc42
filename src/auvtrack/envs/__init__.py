"""Gymnasium environments on the compiled engine (the ``envs`` extra).

``import auvtrack.envs`` registers ``auvtrack/Tracking-v0`` (:class:`TrackingEnv`, vector
entry point :class:`TrackingVectorEnv`); ``gymnasium.make("auvtrack.envs:auvtrack/Tracking-v0")``
imports this module itself. Observation, action and reward: :mod:`auvtrack.envs.task`.
"""
try:
    import gymnasium
except ImportError:  # pragma: no cover - exercised without the extra
    raise ImportError("auvtrack.envs needs gymnasium >= 1.0: pip install 'auvtrack[envs]'") \
        from None

from auvtrack.envs.task import DEFAULT_SCENARIO, DEFAULT_SPEC, OBS_NAMES, Reward
from auvtrack.envs.tracking import TrackingEnv
from auvtrack.envs.vector import TrackingVectorEnv

ENV_ID = "auvtrack/Tracking-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="auvtrack.envs:TrackingEnv",
                       vector_entry_point="auvtrack.envs:TrackingVectorEnv",
                       nondeterministic=False)

__all__ = ["TrackingEnv", "TrackingVectorEnv", "Reward", "ENV_ID", "DEFAULT_SCENARIO",
           "DEFAULT_SPEC", "OBS_NAMES"]
