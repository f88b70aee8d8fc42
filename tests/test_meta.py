"""Guards on documentation and conventions (python-control style meta-tests)."""
import inspect
import re
from pathlib import Path

import auvtrack.core.controllers as kc
import auvtrack.core.vehicle as kv

ROOT = Path(__file__).resolve().parents[1]
PHYSICS = [kv.mass_matrix, kv.model_matrices, kv.crossflow_drag, kv.plant_rhs,
           kc.invert_model, kc.ct_servo, kc.ct_command, kc.sm_command,
           kc.parameter_functions, kc.parameterized_law, kc.ad_command, kc.regressor,
           kc.ad_state_rate]


def test_physics_kernels_cite_the_seed():
    for f in PHYSICS:
        doc = inspect.getdoc(f.py_func) or ""
        assert re.search(r"Eqs?\. \(\d+|§\d", doc), f"{f.__name__} cites no seed equation"


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"^make test\b.*$", readme, re.M)
    assert m, "README shows no `make test`"
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln.strip() and not ln.startswith("#") and not ln.startswith("set ")
          and not ln.startswith("cd ")]
    assert ci[-1] == "make test"
    # before it, only the installation of the browser the report's test loads it in
    assert len(ci) == 2 and ci[0].startswith("command -v chromium >/dev/null ||")
    assert "apt-get install -y -q chromium" in ci[0]


def test_user_facing_text_speaks_of_the_seed_and_auvtrack_not_of_issues():
    files = [ROOT / "README.md", *sorted((ROOT / "src").rglob("*.py")),
             *sorted((ROOT / "src").rglob("*.toml"))]
    for f in files:
        for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            assert not re.search(r"\bissues?\b|\btask item|\bsession\b", line, re.I), \
                f"{f.relative_to(ROOT)}:{n}: {line.strip()}"


def test_user_facing_angles_carry_units():
    from auvtrack.engine.simulate import REFERENCE_COLUMNS, RUDDER_COLUMNS, STATE_COLUMNS
    for col in (*STATE_COLUMNS, *REFERENCE_COLUMNS, *RUDDER_COLUMNS):
        if "psi" in col or "delta" in col or col.startswith("r_"):
            assert "_deg" in col, col
