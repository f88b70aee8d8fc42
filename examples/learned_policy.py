"""The linear rudder policy trained by ``examples/train_policy.py``, as a plain-Python law.

    auvtrack run --scenario seed-ct --set rudders.limit_deg=30 \
        --python-law examples/learned_policy.py:LearnedPolicy

``LearnedPolicy`` is a zero-argument factory: it reads the gains from the ``policy.json``
that train_policy.py writes (the file named by the environment variable
``AUVTRACK_POLICY``, default ``policy/policy.json``). The law rebuilds the first nine
entries of the observation of ``auvtrack.envs`` (errors, their rates and the reference's
terms, in L, U, rad and T) from the measurement and the reference (in the same units) and
commands

    rudders = clip(K obs + k0, -1, 1) x limit_deg     (stern, bow; deg)

with K (2 x 9) and k0 (2) the trained gains and limit_deg the scenario's rudder limit.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

POLICY_FILE = "policy/policy.json"
OBS_BOUND = 100.0  # the environment clips each scaled entry to +-100 (auvtrack.envs.task)


class LearnedPolicy:
    """``law(t_T, measurement, reference, actuators) -> (stern_deg, bow_deg)`` of
    :mod:`auvtrack.control.python_law`; ``gain`` (2 x 9) and ``bias`` (2) given, or read from
    ``path`` (default: ``$AUVTRACK_POLICY``, else ``policy/policy.json``)."""

    def __init__(self, gain=None, bias=None, path: str | os.PathLike | None = None):
        if gain is None:
            path = Path(path or os.environ.get("AUVTRACK_POLICY", POLICY_FILE))
            try:
                data = json.loads(path.read_text())
            except (OSError, ValueError) as e:
                raise ValueError(f"cannot read the trained policy {path} ({e}); run "
                                 "examples/train_policy.py --out DIR, then set "
                                 "AUVTRACK_POLICY=DIR/policy.json") from None
            gain, bias = data["gain"], data["bias"]
        self.gain = np.asarray(gain, dtype=float).reshape(2, 9)
        self.bias = np.asarray(bias, dtype=float).reshape(2)

    @staticmethod
    def observation(m, ref) -> np.ndarray:
        """The environment's obs[:9] from a Measurement and a reference sample."""
        obs = np.array([m.y_L - ref.y_d_L, m.ydot_U - ref.ydot_d_U,
                        m.psi_rad - ref.psi_d_rad, m.r_rad_per_T - ref.psidot_d_rad_per_T,
                        ref.ydot_d_U, ref.yddot_d_U_per_T, ref.psi_d_rad,
                        ref.psidot_d_rad_per_T, ref.psiddot_d_rad_per_T2])
        return np.clip(obs, -OBS_BOUND, OBS_BOUND)

    def __call__(self, t_T, measurement, reference, actuators):
        a = np.clip(self.gain @ self.observation(measurement, reference.now) + self.bias,
                    -1.0, 1.0)
        return float(a[0] * actuators.limit_deg), float(a[1] * actuators.limit_deg)
