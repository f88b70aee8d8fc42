"""examples/identify_vehicle.ipynb runs from top to bottom (nbclient): trial logs from
``auvtrack maneuver --log`` → ``identify_vehicle`` → its Monte Carlo spec, run for a few runs."""
import pytest

from notebooks import execute, images

pytest.importorskip("nbformat")
pytest.importorskip("nbclient")


@pytest.mark.slow  # the tutorial's code runs in the default profile (tests/test_docs.py)
def test_identify_vehicle_notebook_executes(monkeypatch):
    outputs, text = execute("identify_vehicle.ipynb", monkeypatch)
    assert images(outputs) == 2  # the identification figure, the drawn plants
    # the design table, the identified derivatives, the campaign's runs
    assert "all candidates together" in text and "prbs stern 60 s" in text
    assert "condition number" in text and "6 runs:" in text and "most correlated" in text
