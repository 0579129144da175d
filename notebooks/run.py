"""Runs the notebooks top to bottom and writes them back with their outputs.

    python notebooks/run.py                         # all six, in their full mode (what is committed)
    python notebooks/run.py 3_the_graph_step.ipynb  # one

Each runs in its own kernel from the notebooks folder, with the modules importable. A notebook that
fails is not written back: the committed one stays as it was, and the error is printed.
"""
import argparse
import glob
import os
import sys
import time

import nbclient
import nbformat

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def execute(path, quick=False, folder=HERE, timeout=900):
    """The notebook at path, run in a fresh kernel with QUICK set as asked (folder: where it runs)."""
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if "parameters" in cell.metadata.get("tags", []):
            cell.source = cell.source.replace("QUICK = False", f"QUICK = {quick}")
    if ROOT not in os.environ.get("PYTHONPATH", "").split(os.pathsep):    # the kernel imports the modules
        os.environ["PYTHONPATH"] = ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")
    nbclient.NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": folder}}).execute()
    return notebook


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the notebooks and write them back with their outputs.")
    parser.add_argument("names", nargs="*", help="notebook file names in notebooks/ (default: all six)")
    args = parser.parse_args(argv)
    paths = [os.path.join(HERE, name) for name in args.names] or sorted(glob.glob(os.path.join(HERE, "*.ipynb")))
    for path in paths:
        start = time.time()
        print(f"running {os.path.basename(path)} ...", flush=True)
        try:
            notebook = execute(path)
        except (nbclient.exceptions.CellExecutionError, FileNotFoundError) as error:
            print(f"{os.path.basename(path)} failed and was not written back:\n{error}", file=sys.stderr)
            return 1
        nbformat.write(notebook, path)
        print(f"  written in {time.time() - start:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
