"""Running an example notebook from top to bottom (nbclient), as the tests of examples/ do."""
import os
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def execute(name: str, monkeypatch) -> tuple[list, str]:
    """The outputs of examples/NAME run in examples/ with this auvtrack, and their text;
    asserts that no cell raised."""
    import nbclient
    import nbformat

    import auvtrack

    # the kernel runs in examples/: give it this auvtrack even when found through a relative path
    package_root = str(Path(auvtrack.__file__).resolve().parents[1])
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [package_root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    nb = nbformat.read(EXAMPLES / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                            resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    return outputs, text


def images(outputs: list) -> int:
    return sum("image/png" in o.get("data", {}) for o in outputs)
