"""The shape of the code: no function runs past a screen, modules import only the ones below them,
and none reaches into another's private names or its command line (each check with a negative
control: a source it must refuse)."""
import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LONGEST = 60

# Every module, each importing only modules before it: the house from the simulators up.
ORDER = ("paper", "episodes", "sims", "gradcheck", "swarmnet", "evaluation", "sampling", "plots", "bench", "cli",
         "baselines", "robots", "experiments")


def modules():
    return sorted(name[:-3] for name in os.listdir(ROOT) if name.endswith(".py"))


def tree(name):
    with open(os.path.join(ROOT, f"{name}.py"), encoding="utf-8") as f:
        return ast.parse(f.read())


def long_functions(module_tree):
    """[(name, lines)] of every function or method longer than LONGEST lines."""
    return [(node.name, node.end_lineno - node.lineno + 1) for node in ast.walk(module_tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= LONGEST]


def imported(module_tree, known):
    """The project modules a module imports at its top level (not in an `if __name__` block), by alias."""
    names = {}
    for node in module_tree.body:
        if isinstance(node, ast.Import):
            names.update({alias.asname or alias.name: alias.name for alias in node.names if alias.name in known})
        elif isinstance(node, ast.ImportFrom) and node.module in known:
            names[node.module] = node.module
    return names


def reaches_in(module_tree, known):
    """[(module, name)] of every private name or `main` of another project module it uses."""
    aliases = imported(module_tree, known)
    return [(aliases[node.value.id], node.attr) for node in ast.walk(module_tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
            and (node.attr.startswith("_") or node.attr == "main")]


def test_every_module_has_its_place_in_the_order_and_the_readme_maps_them_in_it():
    assert set(modules()) == set(ORDER), "add the module to ORDER, above every module that imports it"
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        mapped = re.findall(r"^\| `([a-z_]+)\.py` \|", f.read(), flags=re.MULTILINE)
    assert tuple(mapped) == ORDER


@pytest.mark.parametrize("name", ORDER)
def test_no_function_runs_past_a_screen(name):
    assert long_functions(tree(name)) == []


@pytest.mark.parametrize("name", ORDER)
def test_modules_import_only_the_modules_below_them(name):
    below = set(ORDER[:ORDER.index(name)])
    assert set(imported(tree(name), set(ORDER)).values()) <= below


@pytest.mark.parametrize("name", ORDER)
def test_no_module_uses_another_modules_private_names_or_its_command_line(name):
    assert reaches_in(tree(name), set(ORDER)) == []


def test_the_checks_refuse_what_they_are_for():
    body = "\n".join(f"    x = {i}" for i in range(LONGEST))
    assert long_functions(ast.parse(f"def long():\n{body}\n")) == [("long", LONGEST + 1)]
    assert long_functions(ast.parse(f"def short():\n{body[:body.rindex(chr(10))]}\n")) == []
    source = ast.parse("import swarmnet as sn\nimport cli\nsn._batches()\ncli.main(['train'])\nsn.train()\n")
    assert reaches_in(source, {"swarmnet", "cli"}) == [("swarmnet", "_batches"), ("cli", "main")]
    upwards = ast.parse("import experiments\nif __name__ == '__main__':\n    import cli\n")
    assert imported(upwards, set(ORDER)) == {"experiments": "experiments"}


READING_PATH = 1100
# What a reader of swarmnet.py came for, all within its first READING_PATH lines, in this order.
THE_MODEL = ("dense_forward", "dense_backward", "conv_time_backward", "Config", "Graph", "step_forward", "step_backward",
             "rollout_forward", "rollout_backward", "mse_forward", "adam_update", "window_index", "train",
             "training_step", "_run_curriculum")


def reading_path(source):
    """(lines before the first section after the training loop, [top-level names in them])."""
    lines = source.split("\n")
    end = next(i for i, line in enumerate(lines) if re.match(r"# ---- 9\. ", line))
    names = [node.name for node in ast.parse(source).body if hasattr(node, "name") and node.lineno <= end]
    return end, names


def test_the_model_reads_in_one_sitting_from_the_layers_to_the_training_loop():
    with open(os.path.join(ROOT, "swarmnet.py"), encoding="utf-8") as f:
        length, names = reading_path(f.read())
    assert length <= READING_PATH
    assert [name for name in names if name in THE_MODEL] == list(THE_MODEL)
    assert not {"save_checkpoint", "resume", "BatchGraph", "evaluate_windows"} & set(names)   # after the loop
    padded = "def train():\n    pass\n" + "\n" * READING_PATH + "# ---- 9. After\ndef resume():\n    pass\n"
    assert reading_path(padded) == (READING_PATH + 2, ["train"])       # the negative control: too long
