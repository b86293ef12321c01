"""examples/tutorial.ipynb runs top to bottom, writes nothing into its working directory, and is stored without outputs."""
from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[2] / "examples" / "tutorial.ipynb"


def test_tutorial_is_stored_without_outputs():
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


@pytest.mark.slow
def test_tutorial_executes(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "passed: yes" in text and "second pass from the checkpoint" in text
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the tracking figure
    assert any("text/html" in o.get("data", {}) for o in outputs)  # the task-switch video
    assert "(in a temporary directory)" in text  # the checkpoint was written ...
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # ... and nothing is left in the working directory
