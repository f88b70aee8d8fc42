"""A campaign's chunks record the source of a user's law (its class's module and the modules
of the compiled functions and helpers it calls): a chunk computed before the law was edited
is computed again, with the edited law's numbers (checked for an edit of the class's
module, which leaves the compiled functions and their disk cache as they were)."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from auvtrack.campaign.chunks import law_files, law_fingerprint
from auvtrack.config.spec import load_spec
from auvtrack.cli import main

ROOT = Path(__file__).resolve().parents[1]

HELPERS = '''
from auvtrack import kernel
from auvtrack.core import controllers as kc


@kernel
def servo(r, ey, eyd, ep, epd, lam_y, lam_psi):
    return kc.ct_servo(r, ey, eyd, ep, epd, lam_y, lam_psi)
'''

KERNELS = '''
from auvtrack import kernel
from auvtrack.core import controllers as kc
from fp_helpers import servo


@kernel
def command(m, r, p, s):
    ey, eyd, ep, epd = kc.tracking_errors(m, r)
    mu, nu = servo(r, ey, eyd, ep, epd, p.lam_y, p.lam_psi)
    return kc.invert_model(mu, nu, m, p)
'''

LAW = '''
from dataclasses import dataclass
from typing import ClassVar

from auvtrack import ComputedTorque, Kernels
from fp_kernels import command

SCALE = {scale}


@dataclass(frozen=True)
class ScaledCT(ComputedTorque):
    """Computed torque with its gains scaled by SCALE (a user's law in three files)."""

    kernels: ClassVar[Kernels] = Kernels(command)

    def params(self):
        p = super().params()
        return p._replace(lam_y=p.lam_y * SCALE, lam_psi=p.lam_psi * SCALE)
'''

SPEC = '''
name = "fingerprint"
runs = 4
seed = 2
chunk_runs = 2
[scenario.controller]
kind = "{kind}"
lambda = [{lam}, {lam}]
[scenario.reference]
kind = "sines"
y = [{{ amplitude = 2.0, omega = 1.0 }}]
psi = [{{ amplitude_rad = 1.0, omega = 2.0, phase_deg = 90.0 }}]
[scenario.rudders]
limit_deg = inf
[scenario.settings]
dt = 0.001
t_final = 1
[uncertain]
initial.y = {{ dist = "normal", mean = 0.0, std = 0.1 }}
'''


def _rms(folder):
    with open(folder / "summary.csv") as f:
        return [float(r["rms_error_y_L"]) for r in csv.DictReader(f)]


def _write_law(tmp_path, scale):
    (tmp_path / "fp_helpers.py").write_text(HELPERS)
    (tmp_path / "fp_kernels.py").write_text(KERNELS)
    (tmp_path / "fp_law.py").write_text(LAW.format(scale=scale))


def _campaign(tmp_path, spec, out):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), str(tmp_path)]))
    done = subprocess.run([sys.executable, "-m", "auvtrack", "montecarlo", str(spec), "--out",
                           str(out), "--no-progress"], env=env, cwd=tmp_path, text=True,
                          capture_output=True, timeout=900)
    assert done.returncode == 0, done.stderr
    return done


def test_law_files_are_the_law_and_its_helpers(tmp_path, monkeypatch):
    _write_law(tmp_path, 1.0)
    monkeypatch.syspath_prepend(str(tmp_path))
    import fp_law
    assert [p.name for p in law_files(fp_law.ScaledCT)] == ["fp_helpers.py", "fp_kernels.py",
                                                           "fp_law.py"]
    builtin = tmp_path / "builtin.toml"
    builtin.write_text(SPEC.format(kind="computed_torque", lam=5.0))
    assert law_fingerprint(load_spec(str(builtin))) == ("built-in", ())


def _in_process(tmp_path, spec, out, monkeypatch, capsys):
    """The campaign in this process, the law imported afresh from ``tmp_path``."""
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("fp_law", "fp_kernels", "fp_helpers"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    capsys.readouterr()
    assert main(["montecarlo", str(spec), "--out", str(out), "--no-progress"]) == 0
    return capsys.readouterr().out


def test_editing_a_users_law_recomputes_the_campaigns_chunks(tmp_path, monkeypatch, capsys):
    """One folder: computed, reused, and, in a new process with the law's module edited
    (its gains scaled by 0.8), computed again — then equal to the built-in computed torque
    with λ = 4 instead of 5 (an independent law), run by run."""
    _write_law(tmp_path, 1.0)
    spec, out = tmp_path / "mine.toml", tmp_path / "mc"
    spec.write_text(SPEC.format(kind="fp_law:ScaledCT", lam=5.0))
    assert "computed 2 chunks, reused 0" in _in_process(tmp_path, spec, out, monkeypatch, capsys)
    first = _rms(out)
    assert "computed 0 chunks, reused 2" in _in_process(tmp_path, spec, out, monkeypatch, capsys)
    (tmp_path / "fp_law.py").write_text(LAW.format(scale=0.8))
    again = _campaign(tmp_path, spec, out)
    assert "computed 2 chunks, reused 0" in again.stdout
    assert again.stderr.count("computed with another version of the law's source "
                              "(fp_helpers.py, fp_kernels.py, fp_law.py)") == 2
    edited = _rms(out)
    for lam, rows in ((5.0, first), (4.0, edited)):
        builtin = tmp_path / f"builtin-{lam}.toml"
        builtin.write_text(SPEC.format(kind="computed_torque", lam=lam))
        assert main(["montecarlo", str(builtin), "--out", str(tmp_path / f"b{lam}"),
                     "--no-progress"]) == 0
        assert rows == pytest.approx(_rms(tmp_path / f"b{lam}"), rel=1e-10)
    assert first != pytest.approx(edited, rel=1e-3)
    capsys.readouterr()
