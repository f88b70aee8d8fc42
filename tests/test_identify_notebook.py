"""examples/identify_vehicle.ipynb runs from top to bottom (nbclient): trial logs from
``auvtrack maneuver --log`` → ``identify_vehicle`` → its Monte Carlo spec, run for a few runs."""
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "identify_vehicle.ipynb"


def test_identify_vehicle_notebook_executes(monkeypatch):
    import auvtrack

    # the kernel runs in examples/: give it this auvtrack even when found through a relative path
    package_root = str(Path(auvtrack.__file__).resolve().parents[1])
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [package_root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2  # the identification figure, the drawn plants
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    # the design table, the identified derivatives, the campaign's runs
    assert "all candidates together" in text and "prbs stern 60 s" in text
    assert "condition number" in text and "6 runs:" in text and "most correlated" in text
