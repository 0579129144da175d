"""Let the tests import the top-level modules (sims, swarmnet, robots) from the repository root."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
