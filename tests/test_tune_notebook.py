"""examples/tune_gains.ipynb runs from top to bottom (nbclient): spec → tuned gains →
verification on fresh runs → the tuned spec as a campaign."""
import re

import pytest

from notebooks import execute, images

pytest.importorskip("nbformat")
pytest.importorskip("nbclient")
pytest.importorskip("optuna")


@pytest.mark.slow
def test_tune_gains_notebook_executes(monkeypatch):
    outputs, text = execute("tune_gains.ipynb", monkeypatch)
    assert images(outputs) == 1  # tuning.png
    assert "untuned:" in text and "best:" in text and "tuned-spec.toml" in text
    tuned, untuned = (int(n) for n in re.findall(r"on 200 fresh runs \(seed 2\): (\d+) failed",
                                                 text))
    assert tuned < untuned  # the tuned gains fail less often on runs the search never saw
    assert f"failed (verification: {tuned})" in text
