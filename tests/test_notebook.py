"""examples/own_controller.ipynb runs from top to bottom (nbclient), figures inline."""
import pytest

from notebooks import execute, images

pytest.importorskip("nbformat")
pytest.importorskip("nbclient")


@pytest.mark.slow  # the tutorial's code runs in the default profile (tests/test_docs.py)
def test_own_controller_notebook_executes(monkeypatch):
    outputs, text = execute("own_controller.ipynb", monkeypatch)
    assert images(outputs) == 3  # the comparison, the Monte Carlo histogram, the sweep
    assert "mine: bounded CT" in text and "baseline-lqr" in text
