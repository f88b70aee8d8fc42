"""Time to identify the eight damping and rudder derivatives of ``seed-physical`` from three
60 s trial logs (``auvtrack identify``), with a warm compile cache.

The logs are written by ``auvtrack maneuver ... --log`` (a stern zigzag 20/20, a bow zigzag
20/20 and a PRBS of both rudders, 10 Hz, stated sensor noise) from the vehicle with its
derivatives moved by up to 20 %. Printed: the first call in a fresh process with an
empty numba cache (the replay kernel compiled) and with the disk cache, the warm identification (best of several), and as the
baseline measured in the same run one replay of the three logs through the plant, with
the ratio of the two (the identification costs that many simulations of the logs) and the
load average beside each figure (the machine may be shared).

Usage: python bench/bench_identify.py [--quick]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NOISE = "psi_deg=0.1,r_deg_per_s=0.02,v_m_per_s=0.005,x_m=0.2,y_m=0.2"
MOVES = {"Y_v": 1.15, "Y_r": 0.85, "N_v": 1.2, "N_r": 0.9, "Y_delta_s": 1.1,
         "Y_delta_b": 0.9, "N_delta_s": 0.85, "N_delta_b": 1.18}
TRIALS = (("zigzag", "stern", 2), ("zigzag", "bow", 3), ("prbs", "both", 4))


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def make_logs(folder: Path) -> list[Path]:
    from auvtrack.cli import main
    from auvtrack.model.vehicle import load_vehicle

    base = load_vehicle("seed-physical")
    truth = folder / "truth.toml"
    text = (Path(__file__).resolve().parents[1] / "src/auvtrack/data/vehicles/seed-physical.toml"
            ).read_text()
    lines = []
    for line in text.splitlines():
        name = line.split("=")[0].strip()
        if name in MOVES:
            line = f"{name} = {getattr(base.coefficients, name) * MOVES[name]!r}"
        lines.append(line)
    truth.write_text("\n".join(lines).replace('name = "seed-physical"', 'name = "truth"') + "\n")
    logs = []
    for kind, rudders, seed in TRIALS:
        path = folder / f"{kind}-{rudders}.csv"
        args = ["maneuver", kind, "--vehicle", str(truth), "--rudders", rudders,
                "--rudder-deg", "20" if kind == "zigzag" else "15", "--duration-s", "60",
                "--log", str(path), "--noise", NOISE, "--seed", str(seed)]
        if kind == "prbs":
            args += ["--hold-s", "4"]
        assert main(args) == 0
        logs.append(path)
    return logs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--child", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args()
    from auvtrack.identify import identify_vehicle, read_log
    from auvtrack.identify.fit import FREEABLE, MAX_DT, parse_noise
    from auvtrack.identify.replay import replay
    from auvtrack.model.vehicle import load_vehicle

    eight = ("Y_v", "Y_r", "N_v", "N_r", "Y_delta_s", "Y_delta_b", "N_delta_s", "N_delta_b")
    assert set(eight) <= set(FREEABLE)
    noise = parse_noise(NOISE)
    if args.child is not None:  # the cold call, in a fresh process
        t0 = time.perf_counter()
        identify_vehicle(args.child, "seed-physical", free=eight, noise=noise)
        print(f"{time.perf_counter() - t0:.3f}")
        return
    base = load_vehicle("seed-physical")
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):
            paths = make_logs(Path(tmp))
        for label, env in (("cold compile (an empty numba cache)",
                            {"NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cache")}),
                           ("first call, kernel from the disk cache", {})):
            run = subprocess.run([sys.executable, __file__, "--child", *map(str, paths)],
                                 capture_output=True, text=True, check=True,
                                 env={**os.environ, **env})
            print(f"{label}, in a fresh process: {float(run.stdout.split()[-1]):.2f} s  "
                  f"[{load()}]")
        logs = [read_log(p, base) for p in paths]
        repeats = 2 if args.quick else 5
        best, result = float("inf"), None
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = identify_vehicle(logs, base, free=eight, noise=noise)
            best = min(best, time.perf_counter() - t0)
        c = base.coefficients.as_array()
        xi, w = base.drag.quadrature()

        def one_replay():
            for lg in logs:
                replay(c, xi, w, [0, 0, 0, 0, 0], lg.t_T, lg.stern_deg, lg.bow_deg, MAX_DT)

        one_replay()
        sim = float("inf")
        for _ in range(20):
            t0 = time.perf_counter()
            one_replay()
            sim = min(sim, time.perf_counter() - t0)
    worst = max(abs(result.estimates[n] / (getattr(base.coefficients, n) * MOVES[n]) - 1)
                for n in eight)
    print(f"identify 8 derivatives from 3 x 60 s logs, warm: {best:.3f} s (best of {repeats}; "
          f"target <= 10 s)  [{load()}]")
    print(f"baseline, one replay of the 3 logs: {1e3 * sim:.2f} ms; identification = "
          f"{best / sim:.0f} replays  [{load()}]")
    print(f"largest error of the estimates: {100 * worst:.2f} % (all identified: "
          f"{all(result.identifiable.values())})")


if __name__ == "__main__":
    main()
