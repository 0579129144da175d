"""The README's results at a glance quote the committed results/*.json: every number in a row's
"measured here" cell is the file's figure to the digits shown (the demo's block is checked in
test_training.py)."""
import json
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# row of the README's table (how it begins) -> (file, the figures its cell quotes, in order: a key
# path into the file, or a number that is a parameter of the run, not a measurement)
QUOTED = {
    "Table I at `--scale small`": ("table1.json", [
        f"rows.authors.{simulator}.swarmnet.authors.{horizon}.mean"
        for simulator in ("boids", "social", "chaser") for horizon in ("5", "40")]),
    "Table II at `--scale small`": ("table2.json", [
        "rows.swarmnet.authors.40.mean", "rows.swarmnet.authors.40.std",
        "rows.decoder-conv-context.authors.40.mean", "rows.decoder-conv-context.authors.40.std"]),
    "the training-set-size figure": ("samples.json", [
        "rows.1000.authors.40.mean", "rows.8000.authors.40.mean", 8000]),
    "one model for any swarm size": ("sizes.json", [
        "rows.single.5.authors.40.mean", "rows.single.40.authors.40.mean", "rows.single_tuned.40.authors.40.mean"]),
}
NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?")


def measured_cell(readme, begins):
    rows = [line for line in readme.splitlines() if line.startswith(f"| {begins}")]
    assert len(rows) == 1, f"expected one README row beginning '{begins}', found {len(rows)}"
    return rows[0].split(" | ")[1]


def lookup(tree, path):
    for key in path.split("."):
        tree = tree[key]
    return tree


def agrees(shown, value):
    """Whether the text `shown` is `value` rounded to the digits it shows."""
    decimals = len(shown.split(".")[1]) if "." in shown else 0
    return abs(float(shown.replace(",", "")) - value) <= 0.5 * 10 ** -decimals * (1 + 1e-9)


@pytest.mark.parametrize("begins", QUOTED)
def test_the_readme_quotes_its_results_file(begins):
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        shown = NUMBER.findall(measured_cell(f.read(), begins))
    name, paths = QUOTED[begins]
    with open(os.path.join(ROOT, "results", name)) as f:
        record = json.load(f)
    expected = [p if isinstance(p, (int, float)) else lookup(record, p) for p in paths]
    assert len(shown) == len(expected), (begins, shown)
    for text, value in zip(shown, expected):
        assert agrees(text, value), f"{begins}: the README says {text}, results/{name} has {value:.6g}"


def test_a_figure_off_by_one_in_its_last_digit_is_caught():
    assert agrees("2.645", 2.644864770243086) and agrees("17.9", 17.893794934315498)
    assert not agrees("2.646", 2.644864770243086) and not agrees("17.8", 17.893794934315498)
