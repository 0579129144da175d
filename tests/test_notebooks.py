"""The teaching notebooks: committed with their outputs, and each runs top to bottom in its quick
mode (QUICK = True in its cell tagged "parameters"), executed on a copy so the committed outputs
stay as they are."""
import glob
import os

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
from notebooks import run  # noqa: E402  (needs nbclient)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


def test_there_are_six_notebooks_in_reading_order():
    names = [os.path.basename(path) for path in NOTEBOOKS]
    assert len(names) == 6 and [name[0] for name in names] == list("123456"), names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_the_committed_notebook_has_its_outputs_and_a_quick_switch(path):
    notebook = nbformat.read(path, as_version=4)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert all(cell.execution_count is not None for cell in code), "run it top to bottom before committing"
    assert any(cell.outputs for cell in code)
    assert not any(output.get("output_type") == "error" for cell in code for output in cell.outputs)
    parameters = [cell for cell in code if "parameters" in cell.metadata.get("tags", [])]
    assert len(parameters) == 1 and "QUICK = False" in parameters[0].source, "commit the default mode"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_the_notebook_runs_top_to_bottom_in_its_quick_mode(path, tmp_path):
    committed = open(path, "rb").read()
    run.execute(path, quick=True, folder=str(tmp_path))          # in a scratch folder: nothing written beside it
    assert open(path, "rb").read() == committed


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_the_notebook_runs_top_to_bottom_in_its_full_mode(path, tmp_path):
    """The committed mode, with every assert in it (notebook 4's "SwarmNet beats copying the last
    state" holds only here); minutes each."""
    run.execute(path, quick=False, folder=str(tmp_path))
