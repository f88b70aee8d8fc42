"""Counter-based random numbers for sensor noise: the same draw for the same
(seed, run, sample, channel) whatever the thread, worker, block or piece order.

``NOISE_STREAM_VERSION`` names the stream; it changes whenever the numbers drawn for the same
counters change, and every output records it. Version 2: the sensed channels are paired
(x, y), (ψ, v), (r, ẏ) and one Box-Muller transform gives both of a pair (version 1 drew
each channel from its own pair of uniforms and used one output).
"""
import numpy as np

from auvtrack.core import jit

NOISE_STREAM_VERSION = 2

GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # 2^64 / golden ratio: Weyl increment of splitmix64
MIX1, MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
SAMPLE_STRIDE = np.uint64(0xD1B54A32D192ED03)


def mix64(z):
    """splitmix64's finalizer: a bijection of uint64 with full avalanche. Works on numpy
    uint64 scalars and arrays in Python (callers silence overflow warnings, the wrap-around
    is intended) and, compiled as :func:`_mix64`, inside kernels; the one mixer of auvtrack's
    counter-based generators (sensor noise here, campaign inputs in ``campaign.distributions``)."""
    z = (z ^ (z >> np.uint64(30))) * MIX1
    z = (z ^ (z >> np.uint64(27))) * MIX2
    return z ^ (z >> np.uint64(31))


_mix64 = jit(inline="always")(mix64)


@jit(inline="always")
def _unit_pair(seed, run, sample, pair):
    """Two independent uniforms, u1 in (0, 1] and u2 in [0, 1), for ``pair`` at ``sample``."""
    key = _mix64(np.uint64(seed) * GOLDEN + np.uint64(run))
    key = _mix64(key ^ (np.uint64(sample) * SAMPLE_STRIDE))
    a = _mix64(key + np.uint64(2 * pair + 1))
    b = _mix64(key + np.uint64(2 * pair + 2))
    u1 = ((a >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740992.0)
    u2 = (b >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return u1, u2


@jit(inline="always")
def gaussian_pair(seed, run, sample, pair):
    """Two independent N(0, 1) draws (both outputs of one Box-Muller transform)."""
    u1, u2 = _unit_pair(seed, run, sample, pair)
    rad = np.sqrt(-2.0 * np.log(u1))
    ang = 2.0 * np.pi * u2
    return rad * np.cos(ang), rad * np.sin(ang)


@jit(inline="always")
def gaussian(seed, run, sample, channel):
    """The N(0, 1) draw of ``channel`` at ``sample`` (one of its pair's two outputs)."""
    z0, z1 = gaussian_pair(seed, run, sample, channel // 2)
    return z0 if channel % 2 == 0 else z1


@jit(inline="always")
def draw_noise(std, seed, run, sample, out):
    """``out[ch] = std[ch]`` · N(0, 1) for every channel with a nonzero ``std`` (channels in
    pairs; a pair with both channels quiet draws nothing, quiet channels keep their value)."""
    for p in range(0, std.shape[0] - 1, 2):
        if std[p] != 0.0 or std[p + 1] != 0.0:
            z0, z1 = gaussian_pair(seed, run, sample, p // 2)
            if std[p] != 0.0:
                out[p] = std[p] * z0
            if std[p + 1] != 0.0:
                out[p + 1] = std[p + 1] * z1
