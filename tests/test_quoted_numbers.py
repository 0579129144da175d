"""Every measured figure that README.md and RESULTS.md quote is the figure of a committed
results/*.json, to the digits shown (the README's demo block is checked in test_training.py):

* the README's results at a glance: every number in a row's "measured here" cell;
* RESULTS.md: every number of every paragraph and table row, in order, is accounted for below
  (RESULTS_MD): a figure read from its file, one derived from the files (a ratio, a fall in per
  cent, a sum of training times), a figure of the paper (paper.py), or a parameter of the run
  written as a plain number;
* the running times and ratios the README and docs/experiments.md quote beside them (QUOTED_ELSEWHERE);
* docs/clone_swarms.md's Boids clone, its sizes and its sensing radii, and its chaser clones,
  number by number as RESULTS.md's (DOCS_CLONE);
* and what RESULTS.md says in words (which model is best, what never hurts, what falls) holds in
  the files, seed by seed.
"""
import dataclasses
import functools
import json
import os
import re

import numpy as np
import pytest

import bench
import episodes as ep
import experiments as ex
import paper
import robots
import sims
import swarmnet as sn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# row of the README's table (how it begins) -> (file, the figures its cell quotes, in order: a key
# path into the file, or a number that is a parameter of the run, not a measurement)
QUOTED = {
    "Table I at `--scale small`": ("table1.json", [
        f"rows.authors.{simulator}.swarmnet.authors.{horizon}.mean"
        for simulator in ("boids", "social", "chaser") for horizon in ("5", "40")]),
    "Table I like for like at `--scale hour`": ("like-for-like.json", [
        *[f"rows.{row}.swarmnet.authors.{horizon}.mean" for row in ("boids", "social", "chaser-chase")
          for horizon in ("5", "40")], 5, 6]),
    "Table II at `--scale small`": ("table2.json", [
        "rows.swarmnet.authors.40.mean", "rows.swarmnet.authors.40.std",
        "rows.decoder-conv-context.authors.40.mean", "rows.decoder-conv-context.authors.40.std"]),
    "the training-set-size figure": ("samples.json", [
        "rows.1000.authors.40.mean", "rows.8000.authors.40.mean", 8000]),
    "one model for any swarm size": ("sizes.json", [
        "rows.single.5.authors.40.mean", "rows.single.40.authors.40.mean", "rows.single_tuned.40.authors.40.mean"]),
}
# a number (1,000 or 0.513, not the 1 of Conv1D) or a time (4h08m counts minutes, 88m31s seconds)
NUMBER = re.compile(r"(?<![\w.])(?:\d+h\d\dm|\d+m\d\ds|\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+(?:\.\d+)?)")
TIME = re.compile(r"(\d+)([hm])(\d\d)[ms]")


def measured_cell(readme, begins):
    rows = [line for line in readme.splitlines() if line.startswith(f"| {begins}")]
    assert len(rows) == 1, f"expected one README row beginning '{begins}', found {len(rows)}"
    return rows[0].split(" | ")[1]


def lookup(tree, path):
    """tree's value at the dotted `path`; a key may hold dots itself ("swarmnet-dt0.1", "p99.9")."""
    keys = path.split(".")
    while keys:
        if isinstance(tree, list):
            tree, keys = tree[int(keys[0])], keys[1:]
            continue
        n = next((n for n in range(len(keys), 0, -1) if ".".join(keys[:n]) in tree), 1)   # the longest key there
        tree, keys = tree[".".join(keys[:n])], keys[n:]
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


# ---- RESULTS.md, number by number ----------------------------------------------------------------

# robots.py's tables of SwarmNet's robots among the rules' (--augment, --replace): (how, N, K).
MIXED = [(how, N, K) for how in ("augment", "replace") for N, K in ((5, 1), (5, 2), (10, 1), (10, 2), (10, 5))]
# The curriculum comparison's trainings (swarm, seed) and curricula (epochs at horizons 1, 3, 5, 10).
CURRICULUM_RUNS = (("boids", 0), ("boids", 1), ("social", 0), ("chaser", 0))
CURRICULA = ("2-1-1-2", "4-2-2-1")
ANNEALED = ("boids", "social", "chaser")     # e2-1-1-1-1: the last 10-step epoch at a quarter of the rate
LAST_STAGE = ("2-1-1-2", "2-1-1-1-1", "2-1-1-2_lr5e-4")   # ... and the 10-step stage at 5e-4
MORE_WORK = ("2-1-1-2", "4-2-2-4", "2-1-1-2_edge256")    # Boids, seed 0: twice the work, the paper's edge widths
MORE_WORK_HOUR_SEEDS = (0, 1, 2)                           # Boids' `4 2 2 4` at the hour scale: the seeds trained
# Boids' 5-step breakdowns by the truth's hardest turn (results/turns/boids_*): models on their test
# episodes, and settings at `--scale small` on the validation ones.
TURNS_TEST = ("hour_e4-2-2-4_seed0", "hour_e4-2-2-4_seed1", "n32000_e1-1-1-1_seed0", "small_e4-2-2-4_seed0", "ours_r0")
TURNS_SPEED = ("hour_geometry_centre_seed0", "hour_geometry_centre_seed1")     # hour-scale Boids broken down by the agents' speed, test episodes
TURNS_SMALL = ("e2-1-1-2", "noise0.15", "noise0", "wd0", "node256", "centre", "geometry")
# --centre against Table I's curriculum, seed 0: the curriculum comparison's authors' data (validation
# and test) and 1,000 episodes of our variant ("SWARM-ours", validation).
CENTRE_DATA = ("boids", "social", "chaser", "boids-ours", "social-ours", "chaser-ours")
# --centre at the hour scale, seed 0: like-for-like row -> (its data, its simulator).
CENTRE_HOUR = {"boids": ("boids-authors", "boids"), "social": ("social-authors", "social"),
               "chaser-chase": ("chaser-authors-chase", "chaser")}
# The rows trained with --geometry --centre at the hour scale, and their training seeds.
BOTH_HOUR = {"boids": (0, 1), "social": (0,), "chaser-chase": (0, 1, 2)}


def wider_arithmetic():
    """A step's multiply-adds with the paper's edge widths over the default's, on 5-agent Boids."""
    kind = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 5)
    graph = sn.Graph.build(kind, ep.edge_types(kind))
    default = sn.CONFIGS["default"]
    wider = dataclasses.replace(default, edge=(256, 256, 128))
    return bench.forward_flops(wider, graph) / bench.forward_flops(default, graph)


# The DAgger run's models: trained on the demonstrations, the controls, the rounds.
# DAgger on the one-hour model: its rounds r1-r4 and their controls c1-c4.
RECIPE_DAGGER = ("r0", "c1", "r1", "c2", "r2", "c3", "r3", "c4", "r4")
DAGGER = ("m0", "c1", "m1", "c2", "m2", "m3", "o1", "o2", "o3") + tuple(f"recipe_{m}" for m in RECIPE_DAGGER)
DAGGER_SEED3 = tuple(f"recipe_{model}_seed3" for model in RECIPE_DAGGER)      # the clones alone, seed 3's starts
# The same work on more episodes: (episodes, epochs) of the two trainings of each swarm and seed.
SAME_WORK = (("1000", "2-1-1-2"), ("1600", "1-1-1-1"))
LIKE_SEEDS = (0, 1, 2)
# Our variant at the hour scale: each row's data file (each trained with LIKE_SEEDS).
OURS_LIKE = {"boids": "boids-ours", "social": "social-ours", "chaser-chase": "chaser-ours-chase",
             "chaser-all-pairs": "chaser-ours"}
OURS_CHASER = ("chaser-chase", "chaser-all-pairs")


def hour_file(data, seed, evaluation=True, epochs="2-1-1-2", model="swarmnet"):
    """results/'s file (without .json) of an hour-scale SwarmNet (`model`: "swarmnet-centre" with
    --centre) trained on `data`'s 20,000 episodes with `seed`: its evaluation, or its training record."""
    data = f"{data}-20000-seed0"
    trained = f"work/hour/{data}__{model}__e{epochs}__seed{seed}"
    return f"{trained}__on__{data}__steps5-40" if evaluation else trained


def hour_figure(data, seed, steps, epochs="2-1-1-2", model="swarmnet"):
    """That file's SwarmNet figure at `steps`, authors' convention."""
    return at(hour_file(data, seed, epochs=epochs, model=model), f"horizons.{steps}.authors.swarmnet")


def ours_like_file(row, seed, evaluation=True):
    """The file of our variant's like-for-like `row` trained with `seed`."""
    return hour_file(OURS_LIKE[row], seed, evaluation)


RESULT_FILES = ("table1", "table2", "samples", "sizes", "chaser", "helbing", "figures", "like-for-like",
                "robots/clone") + tuple(
    f"robots/{how}_{N}_{K}" for how, N, K in MIXED) + tuple(
    f"robots/dagger/{model}{part}" for model in DAGGER for part in ("", "_eval")) + tuple(
    f"robots/dagger/{model}" for model in DAGGER_SEED3) + tuple(
    f"curriculum/{swarm}_e{tag}_seed{seed}_{split}" for swarm, seed in CURRICULUM_RUNS
    for tag in CURRICULA for split in ("val", "test")) + tuple(
    f"curriculum/{swarm}_e{tag}_seed0_val" for swarm in ANNEALED for tag in LAST_STAGE[1:]) + tuple(
    f"curriculum/boids_e{tag}_seed0_val" for tag in MORE_WORK[1:]) + tuple(
    f"same-work/{swarm}_n{n}_e{tag}_seed{seed}_val" for swarm in ("boids", "social", "chaser") for seed in (0, 1)
    for n, tag in SAME_WORK) + tuple(
    f"same-work/{swarm}_n32000_e1-1-1-1_seed0_{split}" for swarm in ("boids", "social", "chaser")
    for split in ("test", "val")) + tuple(
    ours_like_file(row, seed, evaluation) for row in OURS_LIKE for seed in LIKE_SEEDS
    for evaluation in (False, True)) + tuple(
    hour_file("boids-authors", seed, evaluation, "4-2-2-4") for seed in MORE_WORK_HOUR_SEEDS
    for evaluation in (False, True)) + tuple(
    hour_file(data, 0, evaluation, model=model) for model in ("swarmnet-centre", "swarmnet-geometry")
    for data, _ in CENTRE_HOUR.values() for evaluation in (False, True)) + tuple(
    hour_file(CENTRE_HOUR[row][0], seed, evaluation, model="swarmnet-geometry-centre") for row, seeds in BOTH_HOUR.items()
    for seed in seeds for evaluation in (False, True)) + tuple(
    f"robots/recipe/{name}" for name in ("clone", "clone_velocity", "sizes", "dagger_r4_sizes", "radius",
                                         "dagger_r4_radius", "model_eval", "dagger_r4_eval")) + tuple(
    f"robots/chaser/{name}" for name in ("clone", "chase_graph", "every_pair", "model_eval")) + tuple(
    f"turns/boids_{name}_test" for name in TURNS_TEST + TURNS_SPEED) + tuple(
    f"turns/boids_small_{name}_seed0_val" for name in TURNS_SMALL) + tuple(
    f"curriculum/{data}_e{tag}_seed0_{split}" for data in CENTRE_DATA
    for tag in ("2-1-1-2", "2-1-1-2_centre", "2-1-1-2_geometry")
    for split in (("val", "test") if "-ours" not in data else ("val",))) + tuple(
    f"curriculum/boids_e2-1-1-2_{tag}_seed1_{split}" for tag in ("centre", "geometry") for split in ("val", "test")) + tuple(
    f"curriculum/{data}_e2-1-1-2_geometry_centre_seed0_val" for data in CENTRE_DATA)


@functools.lru_cache(maxsize=None)
def results_files():
    files = {}
    for name in RESULT_FILES:
        with open(os.path.join(ROOT, "results", f"{name}.json")) as f:
            files[name] = json.load(f)
    return files


class Figure:
    """A measured figure: what it is (named in a failure) and how it is read or derived from the files."""

    def __init__(self, what, compute):
        self.what, self.compute = what, compute

    def __call__(self, files):
        return self.compute(files)


def at(name, path):
    return Figure(f"results/{name}.json {path}", lambda files: lookup(files[name], path))


def t1(simulator, model, steps, stat="mean", variant="authors", convention="authors"):
    """Table I's cell: the authors' data variant and convention unless told."""
    return at("table1", f"rows.{variant}.{simulator}.{model}.{convention}.{steps}.{stat}")


def t2(model, steps, stat="mean", convention="authors"):
    return at("table2", f"rows.{model}.{convention}.{steps}.{stat}")


def samples(demonstrations, steps):
    return at("samples", f"rows.{demonstrations}.authors.{steps}.mean")


def sizes(row, agents, steps, convention="authors"):
    return at("sizes", f"rows.{row}.{agents}.{convention}.{steps}.mean")


def chase(variant, row, steps, stat="mean", convention="authors"):
    """The chaser experiment's cell: SwarmNet (Context) given the chase graph ("swarmnet-chase") or every pair."""
    return at("chaser", f"rows.{variant}.{row}.{convention}.{steps}.{stat}")


def like(row, steps, convention="authors", stat="mean"):
    """The like-for-like experiment's SwarmNet (Context) cell over its seeds ("values.k": seed k's)."""
    return at("like-for-like", f"rows.{row}.swarmnet.{convention}.{steps}.{stat}")


def like_seeds(row, steps):
    """The cell's value of each training seed, authors' convention."""
    return [like(row, steps, stat=f"values.{k}") for k in range(len(LIKE_SEEDS))]


LIKE_SWARMS = (("boids", "boids"), ("social", "social"), ("chaser-chase", "chaser"))
# The cells below the paper's, each checked to be so (the count is quoted).
LIKE_BEATEN = [(row, steps) for row, _ in LIKE_SWARMS for steps in (5, 40) if (row, steps) != ("boids", 5)]


def helbing(row, steps, stat="mean", convention="authors"):
    """The helbing experiment's cell: one kind of training (HELBING_ROWS), over its seeds."""
    return at("helbing", f"rows.{row}.{convention}.{steps}.{stat}")


def helbing_row(row, spread=True):
    return [figure for steps in (1, 5, 10, 20, 40)
            for figure in [helbing(row, steps)] + ([helbing(row, steps, "std")] if spread else [])]


def paper1(model, simulator, steps, stat=0):
    return Figure(f"paper.TABLE1 {model} {simulator} {steps}",
                  lambda files: paper.TABLE1[model][simulator][steps][stat])


def paper2(model, steps, stat=0):
    return Figure(f"paper.TABLE2 {model} {steps}", lambda files: paper.TABLE2[model][steps][stat])


def ratio(a, b):
    return Figure(f"({a.what}) / ({b.what})", lambda files: a(files) / b(files))


def per(figure, whole):
    """`figure` as parts in `whole` (a billion: 1e9)."""
    return Figure(f"({figure.what}) in parts per {whole:g}", lambda files: figure(files) * whole)


def fall(before, after):
    """By how many per cent `after` is below `before`."""
    return Figure(f"per cent by which ({after.what}) is below ({before.what})",
                  lambda files: 100 * (1 - after(files) / before(files)))


def rise(before, after):
    return Figure(f"per cent by which ({after.what}) is above ({before.what})",
                  lambda files: 100 * (after(files) / before(files) - 1))


def least(what, figures):
    return Figure(f"the least of {what}", lambda files: min(f(files) for f in figures))


def most(what, figures):
    return Figure(f"the most of {what}", lambda files: max(f(files) for f in figures))


def scaled(figure, factor, what):
    return Figure(f"({figure.what}) {what}", lambda files: figure(files) * factor)


def in_minutes(figure):
    return scaled(figure, 1 / 60, "in minutes")


def _trainings(files, name, seeds, match):
    """The training seconds of `name`'s checkpoints of training seeds `seeds` (all if None) whose file
    name contains `match`."""
    return [seconds for file, seconds in files[name]["training_seconds"].items()
            if match in file and (seeds is None or int(re.search(r"__seed(\d+)", file).group(1)) in seeds)]


def trained(name, seeds=None, match=""):
    """The seconds of training of those checkpoints, in all."""
    return Figure(f"results/{name}.json training_seconds of seeds {seeds or 'all'} {match}".rstrip(),
                  lambda files: sum(_trainings(files, name, seeds, match)))


def trainings(name, seeds=None, match=""):
    """How many trainings those are."""
    return Figure(f"the number of results/{name}.json trainings of seeds {seeds or 'all'} {match}".rstrip(),
                  lambda files: len(_trainings(files, name, seeds, match)))


def wall(name):
    return at(name, "wall_seconds_this_run")


# Table I's seed 1 and Table II's seeds 1 and 2 ran with --jobs 2 on an idle machine; seed 0 of both
# one training at a time beside other work.
TABLE2_CORE_USE = Figure("per cent of results/table2.json's wall time x jobs that seeds 1 and 2 trained",
                         lambda files: 100 * trained("table2", {1, 2})(files)
                         / (files["table2"]["jobs"] * files["table2"]["wall_seconds_this_run"]))
TABLE2_SEED = scaled(trained("table2", {1, 2}), 1 / 2, "per seed")
TABLE1_SEED1_TIME = trained("table1", {1})


def in_two_workers(seconds):
    """The minutes `seconds` of training take in two workers that keep the cores as busy as Table II's did."""
    return Figure(f"({seconds.what}) in minutes / 2 workers / Table II's use of the cores",
                  lambda files: seconds(files) / 60 / 2 / (TABLE2_CORE_USE(files) / 100))


TABLE1_SHARED = Figure("results/table1.json's seed-1 trainings that results/table2.json made",
                       lambda files: len([file for file in files["table1"]["training_seconds"]
                                          if "__seed1" in file and file in files["table2"]["training_seconds"]]))
TABLE1_SEED1_RAN = Figure("results/table1.json's seed-1 trainings that results/table2.json did not make",
                          lambda files: trainings("table1", {1})(files) - TABLE1_SHARED(files))


def paper_scale_hours(name):
    """`experiments.py list`'s expected training at --scale paper, one seed, from the rates of
    results/*.json."""
    def compute(files):
        steps, _ = ex.EXPERIMENTS[name][0](os.path.join(ROOT, "results", "work", "paper"), ex.SCALES["paper"], 1)
        return ex.expected_seconds(steps, ex.measured_rates(os.path.join(ROOT, "results"))) / 3600
    return Figure(f"experiments.py list: {name}'s hours of training at --scale paper", compute)


# The small scale's curriculum as the text says it: 2, 1, 1, 2 epochs at horizons 1, 3, 5, 10.
CURRICULUM = [2, 1, 1, 2, 1, 3, 5, 10]
SIMULATORS = ("boids", "social", "chaser")
SIZES = (3, 5, 7, 10, 20, 40)
LARGER = (7, 10, 20, 40)                     # the sizes the fine-tuning is on
RUNGS = ("nri", "decoder", "decoder-context", "decoder-conv", "decoder-conv-context", "swarmnet")
CONTEXT = "swarmnet"
NO_CONTEXT = "swarmnet-no-context"
WITH_CONTEXT = ("decoder-context", "decoder-conv-context", CONTEXT)       # Table II's rungs with context


def table1_row(model, variant, with_paper):
    """A row of Table I: each column's mean ± std (the paper's mean in brackets, like for like)."""
    return [figure for steps in (5, 40) for simulator in SIMULATORS for figure in
            [t1(simulator, model, steps, "mean", variant), t1(simulator, model, steps, "std", variant)]
            + ([paper1(model, simulator, steps)] if with_paper else [])]


def table1_baseline(method):
    return [t1(simulator, method, steps) for steps in (5, 40) for simulator in SIMULATORS]


def table2_row(model):
    return [figure for steps in (5, 40) for figure in
            (t2(model, steps), t2(model, steps, "std"), paper2(model, steps), paper2(model, steps, 1))]


def samples_row(demonstrations):
    return [demonstrations] + [samples(demonstrations, steps) for steps in (1, 5, 10, 20, 40)]


def sizes_row(row, agents):
    return [sizes(row, n, steps) for n in agents for steps in (5, 40)]


def to_five(agents, steps):
    """The 5-agent model's error on `agents` agents against its error on 5."""
    return ratio(sizes("single", agents, steps), sizes("single", 5, steps))


def mix_to_single(agents, steps):
    return ratio(sizes("mix", agents, steps), sizes("single", agents, steps))


def tuning_gain(row, agents, steps):
    return fall(sizes(row, agents, steps), sizes(f"{row}_tuned", agents, steps))


def _size_ratio_spread(files):
    """How much more or less than in the authors' convention the ratios RESULTS.md quotes (a model on
    n agents against on 5; one model against another on the same size) are in ours, in per cent."""
    rows = files["sizes"]["rows"]
    def error(row, n, steps, convention):
        return rows[row][str(n)][convention][str(steps)]["mean"]
    def spread(a, b):
        return abs((error(*a, "ours") / error(*b, "ours")) / (error(*a, "authors") / error(*b, "authors")) - 1)
    spreads = [spread(("single", n, h), ("single", 5, h)) for n in SIZES for h in (5, 40)]
    spreads += [spread((row, n, h), (other, n, h)) for row in rows for other in rows for n in map(int, rows[row])
                if str(n) in rows[other] for h in (5, 40)]
    return 100 * max(spreads)


SIZE_RATIO_SPREAD = Figure("the most per cent by which a ratio of results/sizes.json differs between the conventions",
                           _size_ratio_spread)
CONSTANT_VELOCITY_RATIOS = [ratio(sizes("constant_velocity", n, 40), sizes(row, n, 40))
                            for row, agents in (("single", SIZES), ("mix", SIZES), ("single_tuned", LARGER),
                                                ("mix_tuned", LARGER)) for n in agents]
TUNED_AGAINST_MIX_AT_5 = [Figure(f"per cent between the fine-tuned 5-agent model and {row} on {n} agents at 5 steps",
                                 lambda files, row=row, n=n: 100 * abs(sizes("single_tuned", n, 5)(files)
                                                                       / sizes(row, n, 5)(files) - 1))
                          for row in ("mix", "mix_tuned") for n in LARGER]
TUNING_SECONDS = [Figure(f"results/sizes.json training_seconds of {file}", lambda files, file=file:
                         files["sizes"]["training_seconds"][file])
                  for file in results_files()["sizes"]["training_seconds"] if "__tuned" in file]

# RESULTS.md: section (how its heading begins) -> every paragraph and table row in it that has a
# number, in order: (how it begins, its numbers in order). A plain number is a parameter of the run
# (episodes, seeds, epochs, horizons, sizes); a Figure is checked against the files; a tuple is one
# figure the text gives for each of several.
RESULTS_MD = {
    "# Results": [
        ("Each section is one command", [50000]),
    ],
    "## Do the paper's findings hold here?": [
        ("Every experiment has run at", [1000, 4000, 6, 21, 20, 50000]),
        ("| SwarmNet (Context) is the best model everywhere", [2, 12, 3, 5, 40, 2, 12]),
        ("| context matters most at 40 steps", [
            40, paper1(NO_CONTEXT, "boids", 40), paper1(CONTEXT, "boids", 40), 40,
            paper1(NO_CONTEXT, "boids", 5), paper1(CONTEXT, "boids", 5), 5,
            2, t1("boids", NO_CONTEXT, 40), t1("boids", CONTEXT, 40), 40, t1("boids", NO_CONTEXT, 5),
            t1("boids", CONTEXT, 5), 5, t1("social", NO_CONTEXT, 40), t1("social", CONTEXT, 40),
            t1("social", NO_CONTEXT, 5), t1("social", CONTEXT, 5)]),
        ("| the ladder at 40 steps is not monotone", [
            40, *[paper2(m, 40) for m in RUNGS[1:]], 3, *[t2(m, 40) for m in RUNGS[1:]], 40]),
        ("| the long-horizon error degrades only below", [
            5000, 40, *[samples(n, 40) for n in (1000, 2000, 4000, 8000)], 1000, 2000, 4000, 8000, 8000, 6, 21]),
        ("| SwarmNet (Context) on the three swarms", [
            5, 40, 50000, len(LIKE_SEEDS), ex.SCALES["hour"].episodes * 0.8, len(LIKE_BEATEN), 6, 5,
            ratio(like("boids", 5), paper1(CONTEXT, "boids", 5)), len(LIKE_BEATEN), 6]),
        ("| SwarmNet on Boids:", [
            paper1(CONTEXT, "boids", 5), paper1(CONTEXT, "boids", 40), 5, 40, 50000,
            t1("boids", CONTEXT, 5), t1("boids", CONTEXT, 5, "std"), t1("boids", CONTEXT, 40),
            t1("boids", CONTEXT, 40, "std"), 800, samples(8000, 5), samples(8000, 40), 8000, 40, 800, 8000, 5]),
        ("| one model for other swarm sizes", [
            5, 40, 3, 40, least("the 5-agent model's 40-step error on n agents / on 5", [
                to_five(n, 40) for n in SIZES if n != 5]),
            most("the same", [to_five(n, 40) for n in SIZES if n != 5]), 5,
            least("the fine-tuning's gains at 40 steps", [tuning_gain("single", n, 40) for n in LARGER]),
            most("the same", [tuning_gain("single", n, 40) for n in LARGER])]),
    ],
    "## Table I:": [
        ("1,000 episodes of each swarm", [1000, 800, 100, 0, 0, 1, *CURRICULUM, 3, 10, 2]),
        ("**Time.**", [
            trainings("table1", {0}), 0, trained("table1", {0}), 1, TABLE1_SEED1_TIME, TABLE1_SEED1_RAN,
            wall("table1"), TABLE1_SHARED, in_two_workers(TABLE1_SEED1_TIME), in_minutes(TABLE1_SEED1_TIME), 2,
            TABLE2_CORE_USE, 0, trained("table1", {0}), ratio(trained("table1", {0}), TABLE1_SEED1_TIME)]),
        ("| method | Boids, 5 |", [5, 5, 5, 40, 40, 40]),
        ("| Kipf's NRI |", table1_row("nri", "authors", True)),
        ("| LSTM |", table1_row("lstm", "authors", True)),
        ("| SwarmNet |", table1_row(NO_CONTEXT, "authors", True)),
        ("| **SwarmNet (Context)** |", table1_row(CONTEXT, "authors", True)),
        ("| copy last state |", table1_baseline("copy_last")),
        ("| constant velocity |", table1_baseline("constant_velocity")),
        ("| method | Boids, 5 |", [5, 5, 5, 40, 40, 40]),
        ("| Kipf's NRI |", table1_row("nri", "ours", False)),
        ("| LSTM |", table1_row("lstm", "ours", False)),
        ("| SwarmNet |", table1_row(NO_CONTEXT, "ours", False)),
        ("| **SwarmNet (Context)** |", table1_row(CONTEXT, "ours", False)),
        ("**Where it agrees.**", [
            40, t1("boids", NO_CONTEXT, 40), t1("boids", CONTEXT, 40), 40, t1("boids", NO_CONTEXT, 5),
            t1("boids", CONTEXT, 5), 5, paper1(NO_CONTEXT, "boids", 40), paper1(CONTEXT, "boids", 40),
            paper1(NO_CONTEXT, "boids", 5), paper1(CONTEXT, "boids", 5), t1("social", NO_CONTEXT, 40),
            t1("social", CONTEXT, 40), 40, paper1(NO_CONTEXT, "social", 40), paper1(CONTEXT, "social", 40), 40,
            t1("boids", CONTEXT, 40), t1("boids", CONTEXT, 40, "std"), paper1(CONTEXT, "boids", 40),
            paper1(CONTEXT, "boids", 40, 1)]),
        ("**Where it differs, and why we think so.**", [
            5, t1("social", CONTEXT, 5), paper1(CONTEXT, "social", 5),
            ratio(t1("social", CONTEXT, 5), paper1(CONTEXT, "social", 5)), t1("social", CONTEXT, 40),
            paper1(CONTEXT, "social", 40), 40, t1("chaser", CONTEXT, 5), paper1(CONTEXT, "chaser", 5),
            ratio(t1("chaser", CONTEXT, 5), paper1(CONTEXT, "chaser", 5)), t1("chaser", CONTEXT, 40),
            paper1(CONTEXT, "chaser", 40), 50000, 800]),
        ("The rivals differ in the other direction", [
            40, t1("boids", "lstm", 40), paper1("lstm", "boids", 40), t1("chaser", "lstm", 40),
            paper1("lstm", "chaser", 40), t1("boids", "nri", 40), paper1("nri", "boids", 40), t1("social", "nri", 40),
            paper1("nri", "social", 40), 5, (t1("chaser", "nri", 5), t1("chaser", "lstm", 5)),
            paper1("nri", "chaser", 5), paper1("lstm", "chaser", 5)]),
    ],
    "## The chaser's graph": [
        ("The authors' SwarmNet read its graph", [1000, 800, 100, 0, 1, trainings("chaser"), trained("chaser")]),
        ("| data | graph |", [5, 40]),
        *[(f"| {data} | {graph} |", [figure for steps in (5, 40) for figure in
                                     [chase(variant, row, steps), chase(variant, row, steps, "std")]
                                     + ([paper1(CONTEXT, "chaser", steps)] if paper else [])])
          for data, variant in (("the authors' variant", "authors"), ("our variant", "ours"))
          for graph, row, paper in (("the chase graph", "swarmnet-chase", variant == "authors"),
                                    ("every agent pair", "swarmnet-all-pairs", False))],
        ("**What it shows.**", [
            ratio(chase("authors", "swarmnet-all-pairs", 5), chase("authors", "swarmnet-chase", 5)), 5,
            ratio(chase("authors", "swarmnet-all-pairs", 40), chase("authors", "swarmnet-chase", 40)), 40,
            ratio(chase("ours", "swarmnet-all-pairs", 5), chase("ours", "swarmnet-chase", 5)),
            ratio(chase("ours", "swarmnet-all-pairs", 40), chase("ours", "swarmnet-chase", 40)), 40,
            chase("authors", "swarmnet-chase", 40), paper1(CONTEXT, "chaser", 40),
            fall(paper1(CONTEXT, "chaser", 40), chase("authors", "swarmnet-chase", 40)), 800,
            ratio(chase("authors", "swarmnet-chase", 5), paper1(CONTEXT, "chaser", 5)), 5,
            chase("authors", "swarmnet-all-pairs", 5), chase("authors", "swarmnet-all-pairs", 5, "std"),
            chase("authors", "swarmnet-all-pairs", 40), chase("authors", "swarmnet-all-pairs", 40, "std"),
            t1("chaser", CONTEXT, 5), t1("chaser", CONTEXT, 5, "std"), t1("chaser", CONTEXT, 40),
            t1("chaser", CONTEXT, 40, "std")]),
    ],
    "## Helbing: what holds SwarmNet back": [
        ("SwarmNet (Context) on the authors' Helbing", [
            4, 1, 8, 1, 1, 2, 4, 4000, 3200, 500, 1, 1, 40, *ex.HELBING_DTS, 0.3, 1000, 500, 0, 1,
            trainings("helbing"), trained("helbing")]),
        ("| training | 1 step |", [1, 5, 10, 20, 40]),
        ("| Table I's SwarmNet (Context) |", helbing_row("default")),
        ("| 4 times the epochs at horizon 1 |", [4, 1, *helbing_row("epochs-at-1")]),
        ("| the paper's read-out |", helbing_row("readout-change")),
        ("| no input noise |", helbing_row("no-input-noise")),
        ("| the paper's edge widths 256, 256, 128 |", [256, 256, 128, *helbing_row("wider")]),
        ("| **4 times the episodes** |", [4, *helbing_row("data-4x")]),
        ("| constant velocity |", helbing_row("constant_velocity", spread=False)),
        *[(f"| a state every {dt} s |", [dt, *helbing_row(f"swarmnet-dt{dt}")]) for dt in ex.HELBING_DTS],
        ("**What it shows.**", [
            4, ratio(helbing("default", 5), helbing("data-4x", 5)), 5,
            ratio(helbing("default", 40), helbing("data-4x", 40)), 40, helbing("data-4x", 5), helbing("data-4x", 40),
            paper1(CONTEXT, "social", 5), paper1(CONTEXT, "social", 40),
            ratio(helbing("data-4x", 5), paper1(CONTEXT, "social", 5)), 5, 40, 3200, 50000,
            helbing("wider", 5), helbing("wider", 40),
            ratio(trained("helbing", match="swarmnetedge256"), trained("helbing", match="authors-1000-seed0__swarmnet__e2")),
            1, 5, 40, fall(helbing("default", 1), helbing("no-input-noise", 1)), 4, 1, 800]),
        ("**Another dt, and the walls.**", [
            ratio(helbing("default", 1), helbing("swarmnet-dt0.1", 1)), 0.1,
            ratio(helbing("default", 1), helbing("swarmnet-dt0.05", 1)), 0.05, 5,
            ratio(helbing("default", 5), helbing("swarmnet-dt0.1", 5)),
            ratio(helbing("default", 5), helbing("swarmnet-dt0.05", 5)), 40,
            ratio(helbing("swarmnet-dt0.1", 40), helbing("default", 40)),
            ratio(helbing("swarmnet-dt0.05", 40), helbing("default", 40)),
            paper1(CONTEXT, "social", 5), paper1(CONTEXT, "social", 40), 4,
            per(at("helbing", "walls.mean"), 1e9), per(at("helbing", "walls.p99.9"), 1e6), 99.9,
            at("helbing", "walls.agent_steps"), 1]),
        ("**The metric's b.**", [
            5, *[like(row, 5, c) for row in ("social", "boids") for c in ("authors", "ours")],
            *[ratio(like(row, 5, "ours"), like(row, 5)) for row in ("social", "boids")],
            40, 60 - 7 - 40 + 1,                                   # windows of 7 states + 40 in 60-step episodes
            *[ratio(like(row, 40, "ours"), like(row, 40)) for row in ("social", "boids")]]),
    ],
    "## Table II:": [
        ("1,000 episodes of the authors' Boids", [
            1000, 800, 100, 0, 0, 1, 2, *CURRICULUM, 3, 10, 0.3, 0, trainings("table2", {0}), trained("table2", {0}),
            1, 2, trainings("table2", {1, 2}), trained("table2", {1, 2}), wall("table2"), TABLE2_CORE_USE]),
        ("| method | 5 steps |", [5, 40]),
        *[(f"| {label} |", table2_row(model)) for label, model in (
            ("Kipf's NRI", "nri"), ("Decoder", "decoder"), ("Decoder (Context)", "decoder-context"),
            ("Decoder+Conv1D", "decoder-conv"), ("Decoder+Conv1D (Context)", "decoder-conv-context"),
            ("**SwarmNet (Context)**", "swarmnet"))],
        ("| copy last state |", [t2("copy_last", 5), t2("copy_last", 40)]),
        ("| constant velocity |", [t2("constant_velocity", 5), t2("constant_velocity", 40)]),
        ("**Where it agrees.**", [
            40, t2("decoder-conv-context", 40), t2(CONTEXT, 40), 5, t2("decoder-conv-context", 5), t2(CONTEXT, 5),
            paper2("decoder-conv-context", 40), paper2(CONTEXT, 40), paper2("decoder-conv-context", 5),
            paper2(CONTEXT, 5), 40, t2(CONTEXT, 40), t2(CONTEXT, 40, "std"), paper2(CONTEXT, 40),
            paper2(CONTEXT, 40, 1), t2("decoder-context", 40), t2("decoder-context", 40, "std"),
            t2("decoder-conv-context", 40), t2("decoder-conv-context", 40, "std")]),
        ("**Where it differs, and why we think so.**", [
            40, least("the rungs without context at 40 steps", [t2("decoder", 40), t2("decoder-conv", 40)]),
            most("the same", [t2("decoder", 40), t2("decoder-conv", 40)]),
            paper2("decoder", 40), paper2("decoder-conv", 40),
            least("the rungs with context at 40 steps", [t2(m, 40) for m in WITH_CONTEXT]),
            most("the same", [t2(m, 40) for m in WITH_CONTEXT]),
            40, paper2("decoder", 40), paper2("decoder-context", 40),
            ratio(t2("decoder", 40), t2("decoder-context", 40)),
            800, 50000, *[paper2(m, 40) for m in RUNGS[1:]], t2("decoder", 40), t2("decoder-conv", 40),
            t2("decoder-context", 40), t2("decoder-conv-context", 40), t2(CONTEXT, 40)]),
        ("At 5 steps every model is", [
            5, least("each rung's 5-step error / the paper's", [ratio(t2(m, 5), paper2(m, 5)) for m in RUNGS]),
            most("the same", [ratio(t2(m, 5), paper2(m, 5)) for m in RUNGS]), 5000, 40, t2("nri", 40),
            t2("nri", 40, "std"), paper2("nri", 40), 5, t2("nri", 40, "std"), t2("nri", 40), 40]),
    ],
    "## Error against the number of training demonstrations": [
        ("SwarmNet (Context) on the authors' Boids", [
            0, *CURRICULUM, 80, 0.8, 0, 1000, 1250, 500, 1, trainings("samples"), trained("samples")]),
        ("| training demonstrations |", [1, 5, 10, 20, 40]),
        *[(f"| {n:,} |", samples_row(n)) for n in (1000, 2000, 4000, 8000)],
        ("**Where it agrees.**", [
            1000, 8000, 1, fall(samples(1000, 1), samples(8000, 1)), 5, fall(samples(1000, 5), samples(8000, 5)),
            20, fall(samples(1000, 20), samples(8000, 20)), 40, fall(samples(1000, 40), samples(8000, 40)),
            1000, samples(1000, 40), 40, t1("boids", "constant_velocity", 40)]),
        ("**Where it differs.**", [
            5000, 8000, 40, fall(samples(1000, 40), samples(2000, 40)), 1000, 2000,
            fall(samples(2000, 40), samples(4000, 40)), 2000, 4000, fall(samples(4000, 40), samples(8000, 40)),
            4000, 8000, 6, 21, 1000, 100000, paper_scale_hours("samples"), 8000, 40, samples(8000, 40),
            paper1(CONTEXT, "boids", 40), 50000, 4000, 40, 4000]),
    ],
    "## The paper's pictures": [
        ("Drawn from the other experiments' own checkpoints", [0, 1000, 500, 2]),
        ("*Fig. 6, the paper's caption", [
            6, at("figures", "rows.fig6.episode"), 4, 8, 12,
            *[at("figures", f"rows.fig6.shifts.{d}.prediction_moved.mean") for d in (4, 8, 12)],
            *[at("figures", f"rows.fig6.shifts.{d}.truth_moved") for d in (4, 8, 12)]]),
        ("*Fig. 8:", [
            8, 1000, at("figures", "rows.fig8.of_episodes"), at("figures", "rows.fig8.predicted.agent_steps.mean"),
            at("figures", "rows.fig8.of_agent_steps"), at("figures", "rows.fig8.predicted.episodes.mean"),
            at("figures", "rows.fig8.truth.agent_steps.mean"), at("figures", "rows.fig8.truth.episodes.mean"), 1000]),
        ("*Fig. 10:", [
            10, 5, 7, *[at("figures", f"rows.fig10.drawn.{i}") for i in (0, 1)], 100,
            at("figures", "rows.fig10.swarmnet.error.mean"), at("figures", "rows.fig10.swarmnet.last_step.mean"),
            at("figures", "rows.fig10.nri.error.mean"), at("figures", "rows.fig10.nri.last_step.mean")]),
    ],
    "## One model for any swarm size": [
        ("Our Boids variant", [
            0, *CURRICULUM, 1000, 5, 800, 200, 3, 5, 7, 10, 20, 800, 100, *SIZES, 100, 5, 80, 1, 3, 2, 1,
            trainings("sizes"), trained("sizes"),
            trained("sizes", match="mix3-5-7-10-20__swarmnet__e2-1-1-2__seed0.npz"),
            wall("sizes"), 40, 5, 40, SIZE_RATIO_SPREAD]),
        ("| model | 3 agents |", list(SIZES)),
        ("| trained on 5 agents |", [5, *sizes_row("single", SIZES)]),
        ("| trained on the mix of 3-20 |", [3, 20, *sizes_row("mix", SIZES)]),
        ("| 5 agents, fine-tuned on that size |", [5, *sizes_row("single_tuned", LARGER)]),
        ("| the mix, fine-tuned on that size |", sizes_row("mix_tuned", LARGER)),
        ("| constant velocity |", sizes_row("constant_velocity", SIZES)),
        ("**What it shows.**", [
            5, 40, 7, 40, least("the 5-agent model's 40-step error on 7 to 40 agents / on 5",
                                [to_five(n, 40) for n in LARGER]),
            most("the same", [to_five(n, 40) for n in LARGER]), 5, to_five(3, 40), 3, 5,
            to_five(10, 5), 5, 10, to_five(20, 5), 20, to_five(40, 5), 40,
            least("constant velocity's 40-step error / each model's", CONSTANT_VELOCITY_RATIOS),
            most("the same", CONSTANT_VELOCITY_RATIOS), 40, 40, (mix_to_single(10, 40), mix_to_single(20, 40)),
            5, 10, 20, mix_to_single(40, 40), 40, 3, mix_to_single(3, 40), 160, 3, 5, 800, 5]),
        ("**Fine-tuning**", [
            least("the fine-tunings' seconds", TUNING_SECONDS), in_minutes(most("the same", TUNING_SECONDS)), 80, 5,
            40, tuning_gain("single", 7, 40), 7, tuning_gain("single", 10, 40), 10, tuning_gain("single", 20, 40), 20,
            tuning_gain("single", 40, 40), 40, 5,
            least("the fine-tuning's gains at 5 steps", [tuning_gain("single", n, 5) for n in LARGER]),
            most("the same", [tuning_gain("single", n, 5) for n in LARGER]), 5, 40, 5, 5,
            most("per cent between the fine-tuned 5-agent model and the mix, at 5 steps", TUNED_AGAINST_MIX_AT_5),
            tuning_gain("mix", 40, 40), 40, 40, 7, rise(sizes("mix", 7, 40), sizes("mix_tuned", 7, 40)), 40, 7]),
        ("**What we do not know.**", [2000, 5, 5, 3, 40]),
    ],
}

def same_work(swarm, n, seed, steps):
    """The validation-file score of the training on n episodes (SAME_WORK), authors' convention."""
    tag = dict(SAME_WORK)[n]
    return at(f"same-work/{swarm}_n{n}_e{tag}_seed{seed}_val", f"horizons.{steps}.authors.swarmnet")


def same_work_row(swarm, seed):
    return [*[same_work(swarm, n, seed, h) for n, _ in SAME_WORK for h in (5, 40)],
            *[fall(same_work(swarm, "1000", seed, h), same_work(swarm, "1600", seed, h)) for h in (5, 40)]]


def lowered(figure, per_cent):
    return Figure(f"({figure.what}) lowered by ({per_cent.what})",
                  lambda files: figure(files) * (1 - per_cent(files) / 100))


BOIDS_SAME_WORK_FALLS = [fall(same_work("boids", "1000", seed, 5), same_work("boids", "1600", seed, 5))
                         for seed in (0, 1)]


def window_steps(episodes, epochs):
    """Training episodes x epochs x horizon, summed over the stages."""
    return 0.8 * episodes * sum(e * h for e, h in zip(epochs, ex.SCALES["hour"].horizons))


def like_seconds(data):
    """The least and the most seconds that the trainings of one row's seeds took."""
    seconds = [at("like-for-like", f"training_seconds.{data}-20000-seed0__swarmnet__e2-1-1-2__seed{seed}.npz")
               for seed in LIKE_SEEDS]
    return [least(f"{data}'s training seconds", seconds), most(f"{data}'s training seconds", seconds)]


def ours_like(row, steps, convention="authors", stat="mean"):
    """Our variant's like-for-like cell: the mean or std over the seeds' evaluations."""
    def cell(files):
        return ex.mean_std(lookup(files[ours_like_file(row, seed)], f"horizons.{steps}.{convention}.swarmnet")
                           for seed in LIKE_SEEDS)[stat]
    return Figure(f"our variant's {row} over seeds {LIKE_SEEDS}: {convention}, {steps} steps, {stat}", cell)


def ours_seconds(rows):
    """The training seconds of every seed measured of our variant's `rows`."""
    return [at(ours_like_file(row, seed, evaluation=False), "seconds") for row in rows for seed in LIKE_SEEDS]


def boids_hour(seed, steps, epochs="2-1-1-2"):
    """One training seed's figure of Boids (authors' variant) at the hour scale, on the like-for-like
    run's test episodes: Table I's curriculum from the like-for-like file, another from its own."""
    if epochs == "2-1-1-2":
        return like("boids", steps, stat=f"values.{seed}")
    return hour_figure("boids-authors", seed, steps, epochs)


def boids_hour_mean(epochs, over_paper=False):
    """Boids' hour-scale 5-step figure over MORE_WORK_HOUR_SEEDS, or that over the paper's."""
    seeds = [boids_hour(seed, 5, epochs) for seed in MORE_WORK_HOUR_SEEDS]
    paper = paper1(CONTEXT, "boids", 5)
    return Figure(f"Boids' hour-scale 5-step mean of {epochs} over seeds {MORE_WORK_HOUR_SEEDS}"
                  f"{' over the paper' * over_paper}", lambda files: (
                      np.mean([seed(files) for seed in seeds]) / (paper(files) if over_paper else 1)))


def more_work_hour_row(seed):
    figures = [boids_hour(seed, steps, epochs) for epochs in ("2-1-1-2", "4-2-2-4") for steps in (5, 40)]
    change = rise if seed == 1 else fall           # as the table says: seed 1's is higher, the others lower
    return [seed, *figures, *[change(boids_hour(seed, h), boids_hour(seed, h, "4-2-2-4")) for h in (5, 40)]]


def more_work_seconds():
    return [at(hour_file("boids-authors", seed, False, "4-2-2-4"), "seconds") for seed in MORE_WORK_HOUR_SEEDS]


OURS_SECONDS = ours_seconds(OURS_CHASER)
BOIDS_5_RATIOS = [ratio(seed, paper1(CONTEXT, "boids", 5)) for seed in like_seeds("boids", 5)]
def centre_hour(steps, row="boids"):
    """A like-for-like row's hour-scale training seed 0 with --centre, authors' convention."""
    return hour_figure(CENTRE_HOUR[row][0], 0, steps, model="swarmnet-centre")


def centre_hour_change(row, steps):
    """By how many per cent --centre lowers the row's seed-0 cell at the hour scale (Helbing's 40 steps: rises)."""
    base = like(row, steps, stat="values.0")
    return rise(base, centre_hour(steps, row)) if (row, steps) == ("social", 40) else fall(base, centre_hour(steps, row))


def centre_hour_row(row):
    return [*[like(row, h, stat="values.0") for h in (5, 40)], *[centre_hour(h, row) for h in (5, 40)],
            *[centre_hour_change(row, h) for h in (5, 40)], *[paper1(CONTEXT, CENTRE_HOUR[row][1], h) for h in (5, 40)]]


CENTRE_HOUR_OVER_PAPER = ratio(centre_hour(5), paper1(CONTEXT, "boids", 5))
# The cells that --geometry raises at the hour scale (seed 0, against the like-for-like run's seed 0).
GEOMETRY_HOUR_HIGHER = {("boids", 5), ("social", 40), ("chaser-chase", 5), ("chaser-chase", 40)}


def geometry_hour(steps, row="boids"):
    """A like-for-like row's hour-scale training seed 0 with --geometry, authors' convention."""
    return hour_figure(CENTRE_HOUR[row][0], 0, steps, model="swarmnet-geometry")


def geometry_hour_change(row, steps):
    """By how many per cent --geometry changes the row's seed-0 cell at the hour scale (up in GEOMETRY_HOUR_HIGHER)."""
    change = rise if (row, steps) in GEOMETRY_HOUR_HIGHER else fall
    return change(like(row, steps, stat="values.0"), geometry_hour(steps, row))


def geometry_hour_row(row):
    return [*[like(row, h, stat="values.0") for h in (5, 40)], *[geometry_hour(h, row) for h in (5, 40)],
            *[geometry_hour_change(row, h) for h in (5, 40)], *[centre_hour(h, row) for h in (5, 40)],
            *[paper1(CONTEXT, CENTRE_HOUR[row][1], h) for h in (5, 40)]]


GEOMETRY_HOUR_OVER_PAPER = ratio(geometry_hour(5), paper1(CONTEXT, "boids", 5))


def both_hour(steps, row="boids", seed=0):
    return hour_figure(CENTRE_HOUR[row][0], seed, steps, model="swarmnet-geometry-centre")


def both_hour_seeds(row, steps):
    return [both_hour(steps, row, seed) for seed in BOTH_HOUR[row]]


def both_hour_mean(row, steps, stat="mean"):
    """The row's --geometry --centre cell over its seeds, authors' convention."""
    return Figure(f"{row}'s --geometry --centre {stat} over seeds {BOTH_HOUR[row]}, {steps} steps",
                  lambda files: ex.mean_std([seed(files) for seed in both_hour_seeds(row, steps)])[stat])


def both_hour_spans(row, steps):
    """The least and most over the row's --geometry --centre seeds, then over its like-for-like seeds."""
    return [f(what, seeds) for what, seeds in (("the pair's seeds", both_hour_seeds(row, steps)),
                                               ("like for like's seeds", like_seeds(row, steps))) for f in (least, most)]


def both_hour_seconds(row, seeds):
    return [at(hour_file(CENTRE_HOUR[row][0], seed, False, model="swarmnet-geometry-centre"), "seconds") for seed in seeds]


def both_hour_row(row):
    return [*[both_hour(h, row) for h in (5, 40)], *[fall(like(row, h, stat="values.0"), both_hour(h, row)) for h in (5, 40)],
            *[centre_hour(h, row) for h in (5, 40)], *[paper1(CONTEXT, CENTRE_HOUR[row][1], h) for h in (5, 40)]]
RESULTS_MD["## Table I like for like"] = [
    ("SwarmNet (Context) alone, on", [
        ex.SCALES["hour"].episodes, ex.SCALES["hour"].episodes * 0.8, ex.SCALES["hour"].test_episodes,
        *ex.SCALES["hour"].epochs, *ex.SCALES["hour"].horizons, *LIKE_SEEDS, 4 * len(LIKE_SEEDS),
        *[figure for d in ("boids-authors", "social-authors", "chaser-authors-chase", "chaser-authors")
          for figure in like_seconds(d)]]),
    ("Normalised MSE on the", [ex.SCALES["hour"].test_episodes]),
    ("| swarm | 5 steps |", [5, 40, 5, 40]),
    *[(f"| {label} |", [like(row, 5), like(row, 5, stat="std"), paper1(CONTEXT, sim, 5),
                        like(row, 40), like(row, 40, stat="std"), paper1(CONTEXT, sim, 40),
                        *[like(row, h, "ours", stat) for h in (5, 40) for stat in ("mean", "std")]])
      for label, row, sim in (("Boids", "boids", "boids"), ("Helbing", "social", "social"),
                              ("Chaser, given the chase graph", "chaser-chase", "chaser"))],
    ("| Chaser, given every agent pair |", [like("chaser-all-pairs", h, c, stat) for c in ("authors", "ours")
                                            for h in (5, 40) for stat in ("mean", "std")]),
    ("**What it shows.**", [
        ex.SCALES["hour"].episodes * 0.8, 50000,
        fall(paper1(CONTEXT, "social", 5), like("social", 5)), fall(paper1(CONTEXT, "social", 40), like("social", 40)),
        5, 40, fall(paper1(CONTEXT, "chaser", 5), like("chaser-chase", 5)),
        fall(paper1(CONTEXT, "chaser", 40), like("chaser-chase", 40)),
        fall(paper1(CONTEXT, "boids", 40), like("boids", 40)), 40, 5, ratio(like("boids", 5), paper1(CONTEXT, "boids", 5)),
        least("Boids' 5-step seeds over the paper's", BOIDS_5_RATIOS), most("the same", BOIDS_5_RATIOS),
        like("boids", 5, stat="std"), paper1(CONTEXT, "boids", 5, 1),
        t1("social", CONTEXT, 5), ratio(t1("social", CONTEXT, 5), paper1(CONTEXT, "social", 5)), 5,
        ex.SCALES["hour"].episodes / ex.SCALES["small"].episodes,
        ratio(like("chaser-all-pairs", 5), like("chaser-chase", 5)), 5,
        ratio(like("chaser-all-pairs", 40), like("chaser-chase", 40)), 40]),
    ("**Our variant.**", [ex.SCALES["hour"].test_episodes]),
    ("| our variant | 5 steps |", [5, 40, 5, 40]),
    *[(f"| {label} |", [ours_like(row, h, c, stat) for c in ("authors", "ours") for h in (5, 40)
                        for stat in ("mean", "std")])
      for label, row in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser-chase"),
                         ("Chaser, given every agent pair", "chaser-all-pairs"))],
    ("Knowing who chases whom lowers", [
        *[figure for h in (5, 40)
          for figure in (ratio(ours_like("chaser-all-pairs", h), ours_like("chaser-chase", h)), h)],
        *[ratio(like("chaser-all-pairs", h), like("chaser-chase", h)) for h in (5, 40)],
        least("our variant's training seconds", OURS_SECONDS), most("our variant's training seconds", OURS_SECONDS),
        least("our Boids' and Helbing's seconds", ours_seconds(("boids", "social"))),
        most("our Boids' and Helbing's seconds", ours_seconds(("boids", "social"))),
        40, 2, hour_figure(OURS_LIKE["social"], 2, 40), 0, 1,
        *[hour_figure(OURS_LIKE["social"], seed, 40) for seed in (0, 1)]]),
    ("**What we do not know.**", [5, 8000, boids_hour_mean("4-2-2-4", True), CENTRE_HOUR_OVER_PAPER, GEOMETRY_HOUR_OVER_PAPER,
                                  ratio(both_hour_mean("boids", 5), paper1(CONTEXT, "boids", 5)),
                                  least("Boids' falls", BOIDS_SAME_WORK_FALLS), most("Boids' falls", BOIDS_SAME_WORK_FALLS)]),
]


def curric(swarm, tag, seed, split, steps):
    """The curriculum comparison's cell: authors' convention, on the validation or test episodes."""
    return at(f"curriculum/{swarm}_e{tag}_seed{seed}_{split}", f"horizons.{steps}.authors.swarmnet")


def curric_row(swarm, seed):
    return [curric(swarm, tag, seed, split, h) for split in ("val", "test") for tag in CURRICULA for h in (5, 40)]


def boids_hour_if(tag):
    """Boids' hour-scale 5-step cell over the paper's, were it lowered as much as `tag` lowers the
    validation error of `2 1 1 2` at `--scale small`."""
    small = ratio(curric("boids", tag, 0, "val", 5), curric("boids", "2-1-1-2", 0, "val", 5))
    return Figure(f"Boids' hour-scale 5-step cell x ({small.what}) over the paper's", lambda files: (
        like("boids", 5)(files) * small(files) / paper1(CONTEXT, "boids", 5)(files)))


RESULTS_MD["### The curriculum, chosen on validation episodes"] = [
    ("The same work in horizon-weighted epochs", [
        sum(e * h for e, h in zip((4, 2, 2, 1), ex.SCALES["hour"].horizons)), *ex.SCALES["hour"].horizons,
        1000, 0, 800, 100, 100, 0, 1]),
    ("(and so for each swarm", [len(CURRICULUM_RUNS) * len(CURRICULA) * 2, 5, 40]),
    ("| Boids, seed 0 |", [0, *curric_row("boids", 0)]),
    ("| Boids, seed 1 |", [1, *curric_row("boids", 1)]),
    ("| Helbing |", curric_row("social", 0)),
    ("| Chaser, given the chase graph |", curric_row("chaser", 0)),
    ("On Helbing and the chaser", [
        fall(curric("social", "2-1-1-2", 0, "val", 5), curric("social", "4-2-2-1", 0, "val", 5)),
        fall(curric("chaser", "2-1-1-2", 0, "val", 5), curric("chaser", "4-2-2-1", 0, "val", 5)), 5,
        fall(curric("boids", "2-1-1-2", 0, "val", 5), curric("boids", "4-2-2-1", 0, "val", 5)), 5, 0,
        rise(curric("boids", "2-1-1-2", 1, "val", 5), curric("boids", "4-2-2-1", 1, "val", 5)), 1,
        5, 50000, ex.SCALES["hour"].episodes * 0.8, 1000, ex.SCALES["hour"].episodes * 0.8]),
    ("**The last stage's learning rate.**", [10, 10, 5, 0]),
    ("| swarm, 5 / 40 steps |", [5, 40, 10]),
    *[(f"| {label} |", [curric(swarm, tag, 0, "val", h) for tag in LAST_STAGE for h in (5, 40)])
      for label, swarm in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser"))],
    ("A gentler last epoch", [
        *[rise(curric(swarm, "2-1-1-2", 0, "val", 5), curric(swarm, "2-1-1-1-1", 0, "val", 5)) for swarm in ANNEALED], 5,
        10, 5, *[fall(curric(swarm, "2-1-1-2", 0, "val", 5), curric(swarm, "2-1-1-2_lr5e-4", 0, "val", 5))
                 for swarm in ("boids", "social")],
        rise(curric("chaser", "2-1-1-2", 0, "val", 5), curric("chaser", "2-1-1-2_lr5e-4", 0, "val", 5)),
        fall(curric("boids", "2-1-1-2", 0, "val", 5), curric("boids", "2-1-1-2_lr5e-4", 0, "val", 5)),
        boids_hour_if("2-1-1-2_lr5e-4")]),
    ("**More work, or wider edge MLPs, on Boids.**", [wider_arithmetic(), 0]),
    ("| Boids, 5 / 40 steps |", [5, 40, 256, 256, 128]),
    ("| validation |", [curric("boids", tag, 0, "val", h) for tag in MORE_WORK for h in (5, 40)]),
    ("Twice the work lowers", [
        5, *[fall(curric("boids", "2-1-1-2", 0, "val", 5), curric("boids", tag, 0, "val", 5)) for tag in MORE_WORK[1:]]]),
    ("At the hour scale it does not hold.", [ex.SCALES["hour"].episodes, ex.SCALES["hour"].episodes * 0.8,
                                             *MORE_WORK_HOUR_SEEDS, ex.SCALES["hour"].test_episodes]),
    ("| Boids at the hour scale, test", [5, 40]),
    *[(f"| seed {seed} |", more_work_hour_row(seed)) for seed in MORE_WORK_HOUR_SEEDS],
    ("On seeds 0 and 2 it lowers", [
        0, 2, 5, *[fall(boids_hour(seed, 5), boids_hour(seed, 5, "4-2-2-4")) for seed in (0, 2)], 1,
        rise(boids_hour(1, 5), boids_hour(1, 5, "4-2-2-4")),
        boids_hour_mean("4-2-2-4"), boids_hour_mean("4-2-2-4", True), boids_hour_mean("2-1-1-2", True),
        0, 1, *more_work_seconds()[:2], 2, more_work_seconds()[2], 5]),
]


def hour_32000(swarm, split, steps):
    """The hour-scale training on 32,000 episodes, one epoch a stage: its own test or validation."""
    return at(f"same-work/{swarm}_n32000_e1-1-1-1_seed0_{split}", f"horizons.{steps}.authors.swarmnet")


RESULTS_MD["### More episodes, fewer epochs: the same work"] = [
    ("The same work in window-steps", [
        window_steps(1600, (1, 1, 1, 1)), window_steps(1000, (2, 1, 1, 2)), 1600, 1280, *ex.SCALES["hour"].horizons,
        1000, 800, 0, 0, 1, 1000, 7]),
    ("(and so for each swarm, seed and file", [len(SIMULATORS) * 2 * len(SAME_WORK), 5, 40]),
    ("| swarm | 1,000 episodes", [1000, 1600, 5, 40]),
    *[(f"| {label}, seed {seed} |", [seed, *same_work_row(swarm, seed)])
      for label, swarm in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser"))
      for seed in (0, 1)],
    ("More episodes at the same work", [
        5, 32000, 32000 * 0.8, window_steps(32000, (1, 1, 1, 1)),
        window_steps(ex.SCALES["hour"].episodes, ex.SCALES["hour"].epochs),
        least("Boids' falls", BOIDS_SAME_WORK_FALLS), most("Boids' falls", BOIDS_SAME_WORK_FALLS), 5,
        lowered(like("boids", 5), most("Boids' falls", BOIDS_SAME_WORK_FALLS)),
        lowered(like("boids", 5), least("Boids' falls", BOIDS_SAME_WORK_FALLS)), paper1(CONTEXT, "boids", 5)]),
    ("At that scale it does not hold on Boids", [32000, 0, 3200, 3200, ex.SCALES["hour"].episodes, 5, 40]),
    ("| swarm | 32,000 ×", [32000, ex.SCALES["hour"].episodes, len(LIKE_SEEDS)]),
    *[(f"| {label} |", [*[hour_32000(swarm, split, h) for split in ("test", "val") for h in (5, 40)],
                        *[like(row, h, stat=stat) for h in (5, 40) for stat in ("mean", "std")]])
      for label, swarm, row in (("Boids", "boids", "boids"), ("Helbing", "social", "social"),
                                ("Chaser, given the chase graph", "chaser", "chaser-chase"))],
    ("So with 16,000 training episodes", [
        ex.SCALES["hour"].episodes * 0.8, 5, hour_32000("boids", "test", 5), like("boids", 5), 40,
        rise(like("boids", 40), hour_32000("boids", "test", 40)),
        *[fall(like("social", h), hour_32000("social", "test", h)) for h in (5, 40)], 5]),
]


def turns(name, path):
    """Boids' 5-step breakdown `name` (TURNS_TEST's, or "small_X_seed0_val"), our convention."""
    file = f"turns/boids_{name}" if name.endswith("_val") else f"turns/boids_{name}_test"
    return at(file, f"breakdown.{path}")


def turn(name, quarter, key="swarmnet"):
    """A quarter (0 the gentlest, 3 the hardest) of the windows by the truth's hardest turn."""
    return turns(name, f"by_turn.{quarter}.{key}")


def turns_row(name, trained):
    return [trained, *[turn(name, q) for q in range(4)], per(turn(name, 3, "share"), 100), turn(name, 3, "at_step_1"),
            turns(name, "swarmnet")]


def hardest_to_fall(name):
    """By how many per cent the hardest quarter's error would have to fall, the others as they are,
    for `name`'s cell to be the paper's (one model's two conventions differ only by their b's)."""
    authors = at(f"turns/boids_{name}_test", "horizons.5.authors.swarmnet")
    def needed(files):
        target = 4 * turns(name, "swarmnet")(files) * paper1(CONTEXT, "boids", 5)(files) / authors(files)
        return 100 * (1 - (target - sum(turn(name, q)(files) for q in range(3))) / turn(name, 3)(files))
    return Figure(f"per cent the hardest quarter of {name} must fall for the paper's cell", needed)


HOUR_TURNS = TURNS_TEST[:3]
SMALL_TURNS = {name: f"small_{name}_seed0_val" for name in TURNS_SMALL}
RESULTS_MD["### Where Boids' 5-step error is"] = [
    ("`eval --breakdown` puts", [5]),
    ("Normalised MSE in our convention", [1]),
    ("| Boids, 5 steps, test |", [5, 1]),
    ("| `4 2 2 4`, seed 0 |", [0, *turns_row(TURNS_TEST[0], ex.SCALES["hour"].episodes * 0.8)]),
    ("| `4 2 2 4`, seed 1 |", [1, *turns_row(TURNS_TEST[1], ex.SCALES["hour"].episodes * 0.8)]),
    ("| 32,000 ×", [32000, *turns_row(TURNS_TEST[2], 32000 * 0.8)]),
    ("| `4 2 2 4`, seed 0, `--scale small` |", [0, *turns_row(TURNS_TEST[3], 800)]),
    ("| our variant, the one-hour model |", turns_row(TURNS_TEST[4], 4000)),
    ("On the authors' Boids the hardest quarter", [
        turn(TURNS_TEST[0], 3, "hardest_turn.0"),
        least("the hardest quarters' starts", [turn(name, 3, "hardest_turn.0") for name in TURNS_TEST[:4]]),
        most("the hardest quarters' starts", [turn(name, 3, "hardest_turn.0") for name in TURNS_TEST[:4]]),
        sims.BoidsParams().max_acceleration,
        least("the hour's hardest shares", [per(turn(name, 3, "share"), 100) for name in HOUR_TURNS]),
        most("the hour's hardest shares", [per(turn(name, 3, "share"), 100) for name in HOUR_TURNS]), 5,
        turn(TURNS_TEST[0], 3, "at_step_1"), turn(TURNS_TEST[0], 0, "at_step_1"),
        ratio(turn(TURNS_TEST[0], 3, "at_step_1"), turn(TURNS_TEST[0], 0, "at_step_1")),
        *[ratio(turn(TURNS_TEST[3], q), turn(TURNS_TEST[0], q)) for q in range(4)],
        paper1(CONTEXT, "boids", 5), hardest_to_fall(TURNS_TEST[0]), 0, hardest_to_fall(TURNS_TEST[1]), 1]),
    ("Five settings on the 800", [800, 0]),
    ("| Boids, validation, 5 steps |", [5]),
    *[(f"| {label} |", [at(f"turns/boids_{SMALL_TURNS[name]}", "horizons.5.authors.swarmnet"),
                        turns(SMALL_TURNS[name], "swarmnet"), turn(SMALL_TURNS[name], 3)])
      for label, name in (("`2 1 1 2`", "e2-1-1-2"), ("`--input-noise 0.15`", "noise0.15"), ("`--input-noise 0`", "noise0"),
                          ("`--weight-decay 0`", "wd0"), ("`--node 256 256`", "node256"),
                          ("`--centre` (the next section)", "centre"), ("`--geometry` (the section after it)", "geometry"))],
    ("Neither the input noise", [
        most("the hardest quarter's rise", [rise(turn(SMALL_TURNS["e2-1-1-2"], 3), turn(SMALL_TURNS[name], 3))
                                            for name in ("noise0.15", "noise0", "wd0")]),
        *[figure for name in ("node256", "centre", "geometry") for figure in (
            fall(turn(SMALL_TURNS["e2-1-1-2"], 3), turn(SMALL_TURNS[name], 3)),
            fall(at(f"turns/boids_{SMALL_TURNS['e2-1-1-2']}", "horizons.5.authors.swarmnet"),
                 at(f"turns/boids_{SMALL_TURNS[name]}", "horizons.5.authors.swarmnet")))], 5]),
]


def centre_fall(data, steps, split="val", seed=0):
    """By how many per cent --centre lowers `data`'s error (Table I's curriculum)."""
    return fall(curric(data, "2-1-1-2", seed, split, steps), curric(data, "2-1-1-2_centre", seed, split, steps))


def centre_cells(data):
    return [*[curric(data, tag, 0, "val", h) for tag in ("2-1-1-2", "2-1-1-2_centre") for h in (5, 40)],
            *[centre_fall(data, h) for h in (5, 40)]]


CENTRE_FALLS = [centre_fall(data, h) for data in CENTRE_DATA for h in (5, 40)]
RESULTS_MD["### Positions about the swarm's centre"] = [
    ("SwarmNet reads every node's absolute", [0, 1000, 800, 100, 100]),
    ("Normalised MSE on the validation", [5, 40]),
    *[(f"| {label} |", centre_cells(swarm) + centre_cells(f"{swarm}-ours"))
      for label, swarm in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser"))],
    ("On every swarm, both variants", [least("--centre's falls", CENTRE_FALLS), most("--centre's falls", CENTRE_FALLS),
                                        *[centre_fall(swarm, h, "test") for swarm in SIMULATORS for h in (5, 40)], 1,
                                        *[centre_fall("boids", h, split, seed=1) for split in ("val", "test")
                                          for h in (5, 40)]]),
    ("At the hour scale the gain shrinks", [ex.SCALES["hour"].episodes, ex.SCALES["hour"].episodes * 0.8, 0,
                                            ex.SCALES["hour"].test_episodes]),
    ("Normalised MSE, the authors' convention, 5 / 40", [5, 40]),
    ("| swarm, hour scale, seed 0 |", [0]),
    *[(f"| {label} |", centre_hour_row(row))
      for label, row in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser-chase"))],
    ("The centred Boids is", [CENTRE_HOUR_OVER_PAPER, paper1(CONTEXT, "boids", 5), 5, centre_fall("boids", 5),
                              5, centre_fall("social", 5), centre_hour_change("social", 5), 40, 40,
                              *[at(hour_file(data, 0, False, model="swarmnet-centre"), "seconds")
                                for data, _ in CENTRE_HOUR.values()]]),
]


def geometry_fall(data, steps, split="val", seed=0):
    """By how many per cent --geometry lowers `data`'s error (Table I's curriculum)."""
    return fall(curric(data, "2-1-1-2", seed, split, steps), curric(data, "2-1-1-2_geometry", seed, split, steps))


BOTH_HIGHER = ("social-ours", 40)     # the one cell where --geometry --centre is above --geometry alone


def both_change(data, steps):
    """By how many per cent --geometry --centre is below --geometry alone (validation, seed 0; above in BOTH_HIGHER)."""
    alone, both = (curric(data, tag, 0, "val", steps) for tag in ("2-1-1-2_geometry", "2-1-1-2_geometry_centre"))
    return rise(alone, both) if (data, steps) == BOTH_HIGHER else fall(alone, both)


def both_cells(data):
    return [*[curric(data, "2-1-1-2_geometry_centre", 0, "val", h) for h in (5, 40)], *[both_change(data, h) for h in (5, 40)]]


def geometry_cells(data):
    return [*[curric(data, tag, 0, "val", h) for tag in ("2-1-1-2", "2-1-1-2_geometry") for h in (5, 40)],
            *[geometry_fall(data, h) for h in (5, 40)], *[curric(data, "2-1-1-2_centre", 0, "val", h) for h in (5, 40)]]


def boids_quarter_fall(quarter):
    return fall(turn(SMALL_TURNS["e2-1-1-2"], quarter), turn(SMALL_TURNS["geometry"], quarter))


GEOMETRY_FALLS = [geometry_fall(data, h) for data in CENTRE_DATA for h in (5, 40)]
GENTLER_FALLS = [boids_quarter_fall(q) for q in range(3)]
BOTH_FALLS = [both_change(data, h) for data in CENTRE_DATA for h in (5, 40) if (data, h) != BOTH_HIGHER]
RESULTS_MD["### The edges' geometry"] = [
    ("Normalised MSE on the validation", [5, 40]),
    *[(f"| {label} |", geometry_cells(swarm) + geometry_cells(f"{swarm}-ours"))
      for label, swarm in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser"))],
    ("Every cell is lower", [least("--geometry's falls", GEOMETRY_FALLS), most("--geometry's falls", GEOMETRY_FALLS),
                             *[geometry_fall(swarm, h, "test") for swarm in SIMULATORS for h in (5, 40)],
                             boids_quarter_fall(3), *[f("the gentler quarters' falls", GENTLER_FALLS)
                                                      for f in (least, most)]]),
    ("A second training seed", [*[geometry_fall("boids", h, split, seed=1) for split in ("val", "test") for h in (5, 40)],
                                1, *[curric("boids", "2-1-1-2_centre", 1, "val", h) for h in (5, 40)]]),
    *[(f"| {label} |", both_cells(swarm) + both_cells(f"{swarm}-ours"))
      for label, swarm in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser"))],
    ("Together they are lower", [least("both settings' falls", BOTH_FALLS), most("both settings' falls", BOTH_FALLS),
                                 BOTH_HIGHER[1], both_change(*BOTH_HIGHER)]),
    ("At the hour scale the geometry's gains", [ex.SCALES["hour"].episodes, 0, ex.SCALES["hour"].test_episodes]),
    ("| swarm, hour scale, seed 0 |", [0]),
    *[(f"| {label} |", geometry_hour_row(row))
      for label, row in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser-chase"))],
    ("With twenty times the data", [
        5, *[f("--geometry's 5-step falls", GEOMETRY_FALLS[::2]) for f in (least, most)],
        geometry_hour_change("social", 5), geometry_hour_change("chaser-chase", 5),
        *[f("the chaser's 5-step seeds", like_seeds("chaser-chase", 5)) for f in (least, most)],
        40, geometry_hour_change("boids", 40), *[f("Boids' 40-step seeds", like_seeds("boids", 40)) for f in (least, most)],
        40, geometry_hour(40, "social"), *[f("Helbing's 40-step seeds", like_seeds("social", 40)) for f in (least, most)],
        *[at(hour_file(data, 0, False, model="swarmnet-geometry"), "seconds") for data, _ in CENTRE_HOUR.values()],
        5, GEOMETRY_HOUR_OVER_PAPER]),
    ("| swarm, hour scale, seed 0 | `--geometry --centre`", [0]),
    *[(f"| {label} |", both_hour_row(row))
      for label, row in (("Boids", "boids"), ("Helbing", "social"), ("Chaser, given the chase graph", "chaser-chase"))],
    ("On Boids the pair is below", [*[f("Boids' 5-step seeds", like_seeds("boids", 5)) for f in (least, most)], 5,
                                    ratio(both_hour(5), paper1(CONTEXT, "boids", 5)),
                                    *[seconds for row in BOTH_HOUR for seconds in both_hour_seconds(row, (0,))]]),
    ("The chaser's pair with training seeds", [
        1, 2, *both_hour_seconds("chaser-chase", (1, 2)),
        *[both_hour_mean("chaser-chase", h, stat) for h in (5, 40) for stat in ("mean", "std")],
        *[like("chaser-chase", h, stat=stat) for h in (5, 40) for stat in ("mean", "std")],
        *[fall(like("chaser-chase", h), both_hour_mean("chaser-chase", h)) for h in (5, 40)],
        5, *both_hour_spans("chaser-chase", 5), 40, *both_hour_spans("chaser-chase", 40)]),
    ("Boids' pair with training seed 1", [
        1, *both_hour_seconds("boids", (1,)), both_hour(5, "boids", 1), both_hour(40, "boids", 1),
        1, *[like("boids", h, stat="values.1") for h in (5, 40)],
        *[fall(like("boids", h, stat="values.1"), both_hour(h, "boids", 1)) for h in (5, 40)],
        5, both_hour_mean("boids", 5), ratio(both_hour_mean("boids", 5), paper1(CONTEXT, "boids", 5))]),
]


def by_speed(name, quarter, key):
    """A quarter (0 the slowest) of `name`'s agents' first predicted steps by their speed."""
    return turns(name, f"by_speed.{quarter}.{key}")


def speed_row(name, quarter):
    return [by_speed(name, quarter, "speed.0"), by_speed(name, quarter, "speed.1"), per(by_speed(name, quarter, "share"), 100),
            *[by_speed(name, quarter, key) for key in ("at_step_1", "true_change", "predicted_change")]]


def predicted_share(name, quarter):
    """The quarter's predicted |dv| in per cent of the truth's."""
    return per(ratio(by_speed(name, quarter, "predicted_change"), by_speed(name, quarter, "true_change")), 100)


RESULTS_MD["### The slow agents' turns"] = [
    ("Inside Boids' windows the error", [0, ex.SCALES["hour"].test_episodes]),
    ("| agents' speed, last input state |", [1, 1]),
    *[(f"| {speed} to", speed_row(TURNS_SPEED[0], q)) for q, speed in enumerate(("0.0005", "1.48", "4.19", "9.29"))],
    ("The slowest quarter", [predicted_share(TURNS_SPEED[0], 0), predicted_share(TURNS_SPEED[0], 3), 1,
                             per(by_speed(TURNS_SPEED[1], 0, "share"), 100),
                             predicted_share(TURNS_SPEED[1], 0), predicted_share(TURNS_SPEED[1], 3),
                             sn.CONFIGS["default"].input_noise, 0, 5,
                             *[at(f"turns/boids_{SMALL_TURNS[name]}", "horizons.5.authors.swarmnet")
                               for name in ("noise0", "e2-1-1-2")]]),
]


def test_the_slowest_agents_carry_most_of_boids_first_step_error_and_are_predicted_to_turn_least():
    files = results_files()
    for name in TURNS_SPEED:                                       # each training seed
        shares = [by_speed(name, q, "share")(files) for q in range(4)]
        assert shares == sorted(shares, reverse=True) and shares[0] > 0.5
        turned = [predicted_share(name, q)(files) for q in range(4)]
        assert turned == sorted(turned) and turned[0] < 70 < 100 < turned[3]


def test_the_edges_geometry_lowers_every_cell_more_than_centred_positions():
    files = results_files()
    for data in CENTRE_DATA:
        for h in (5, 40):
            assert curric(data, "2-1-1-2_geometry", 0, "val", h)(files) < curric(data, "2-1-1-2_centre", 0, "val", h)(files)
    assert all(geometry_fall(swarm, h, "test")(files) > 0 for swarm in SIMULATORS for h in (5, 40))
    for h in (5, 40):                                               # Boids' seed 1 too
        assert curric("boids", "2-1-1-2_geometry", 1, "val", h)(files) < curric("boids", "2-1-1-2_centre", 1, "val", h)(files)
    falls = {swarm: geometry_fall(swarm, 5)(files) for swarm in SIMULATORS}
    assert max(falls, key=falls.get) == "social"                   # Helbing gains most
    assert boids_quarter_fall(3)(files) < min(boids_quarter_fall(q)(files) for q in range(3))


def test_both_settings_together_are_below_the_geometry_alone_but_in_one_cell():
    files = results_files()
    for data in CENTRE_DATA:
        for h in (5, 40):
            alone, both = (curric(data, tag, 0, "val", h)(files) for tag in ("2-1-1-2_geometry", "2-1-1-2_geometry_centre"))
            assert (both > alone) == ((data, h) == BOTH_HIGHER), (data, h)


def hour_copy_last(data, model="swarmnet"):
    """An hour-scale seed-0 evaluation's copy-last figures at 5 and 40 steps: the like-for-like run's
    own where the test episodes are the same."""
    run = json.loads(read(f"results/{hour_file(data, 0, model=model)}.json"))
    return [run["horizons"][h]["authors"]["copy_last"] for h in ("5", "40")]


def test_the_edges_geometry_at_the_hour_scale_raises_the_chasers_error_beyond_its_seeds():
    files = results_files()
    for row in CENTRE_HOUR:
        for h in (5, 40):
            base, geometry = like(row, h, stat="values.0")(files), geometry_hour(h, row)(files)
            assert (geometry > base) == ((row, h) in GEOMETRY_HOUR_HIGHER), (row, h)
        assert hour_copy_last(CENTRE_HOUR[row][0], "swarmnet-geometry") == hour_copy_last(CENTRE_HOUR[row][0])
    assert geometry_hour(5, "chaser-chase")(files) > max(seed(files) for seed in like_seeds("chaser-chase", 5))
    assert geometry_hour(40, "boids")(files) < min(seed(files) for seed in like_seeds("boids", 40))
    cells = [(row, h) for row in CENTRE_HOUR for h in (5, 40)]
    assert sum(centre_hour(h, row)(files) < geometry_hour(h, row)(files) for row, h in cells) == 5


def test_both_settings_at_the_hour_scale_give_boids_lowest_5_step_error_and_the_chaser_more_than_centre_alone():
    files = results_files()
    others = [*like_seeds("boids", 5), centre_hour(5), geometry_hour(5),
              *[hour_figure("boids-authors", seed, 5, "4-2-2-4") for seed in MORE_WORK_HOUR_SEEDS]]
    assert both_hour(5)(files) < min(figure(files) for figure in others)
    assert all(both_hour(h)(files) < centre_hour(h)(files) for h in (5, 40))
    assert all(both_hour(h, "chaser-chase")(files) > centre_hour(h, "chaser-chase")(files) for h in (5, 40))
    for h in (5, 40):                                             # Helbing: below every hour-scale model
        helbing = [*like_seeds("social", h), centre_hour(h, "social"), geometry_hour(h, "social")]
        assert both_hour(h, "social")(files) < min(figure(files) for figure in helbing)
    pair, like_for_like = (seeds("chaser-chase", 5) for seeds in (both_hour_seeds, like_seeds))
    assert max(f(files) for f in pair) < min(f(files) for f in like_for_like)
    for row in BOTH_HOUR:
        assert hour_copy_last(CENTRE_HOUR[row][0], "swarmnet-geometry-centre") == hour_copy_last(CENTRE_HOUR[row][0])


def test_centred_positions_lower_every_swarms_error_on_both_variants_at_both_horizons():
    files = results_files()
    hour = {(row, h): centre_hour_change(row, h)(files) for row in CENTRE_HOUR for h in (5, 40)}
    assert all(change > 0 for cell, change in hour.items() if cell != ("social", 40))   # the hour scale: lower
    assert 0 < hour["social", 40] < 1 and hour["chaser-chase", 40] > 40               # no gain; almost half
    for data, _ in CENTRE_HOUR.values():
        assert hour_copy_last(data, "swarmnet-centre") == hour_copy_last(data)
    assert all(figure(files) > 0 for figure in CENTRE_FALLS)
    assert all(centre_fall(swarm, h, "test")(files) > 0 for swarm in SIMULATORS for h in (5, 40))
    assert all(centre_fall("boids", h, split, seed=1)(files) > 0 for split in ("val", "test") for h in (5, 40))


def test_boids_error_sits_in_the_hardest_turns_where_the_authors_rules_have_no_acceleration_limit():
    files = results_files()
    assert sims.AuthorsBoidsParams().max_acceleration == np.inf
    assert turn("ours_r0", 3, "hardest_turn.1")(files) <= sims.BoidsParams().max_acceleration * (1 + 1e-5)
    for name in TURNS_TEST[:4]:       # the authors' variant: the hardest quarter holds most of the error
        assert turn(name, 3, "share")(files) > 0.75 > 0.5 > turn("ours_r0", 3, "share")(files)
    for name in TURNS_SMALL[1:4]:     # noise and weight decay: the hardest quarter no lower
        assert turn(SMALL_TURNS[name], 3)(files) >= turn(SMALL_TURNS["e2-1-1-2"], 3)(files)
    small, hour = TURNS_TEST[3], TURNS_TEST[0]     # twenty times the data: the hardest quarter gains least
    gains = [turn(small, q)(files) / turn(hour, q)(files) for q in range(4)]
    assert gains[3] == min(gains)


def test_more_episodes_at_the_same_work_are_better_on_every_swarm_seed_and_horizon():
    files = results_files()
    for swarm in SIMULATORS:
        for seed in (0, 1):
            for steps in (5, 40):
                assert same_work(swarm, "1600", seed, steps)(files) < same_work(swarm, "1000", seed, steps)(files)
    # At the hour scale the chaser and Boids gain nothing: above the three seeds' mean (Boids at 5
    # steps within one std of it); Helbing is below it at both horizons.
    assert all(hour_32000("chaser", "test", h)(files) > like("chaser-chase", h)(files) for h in (5, 40))
    assert all(hour_32000("boids", "test", h)(files) > like("boids", h)(files) for h in (5, 40))
    assert hour_32000("boids", "test", 5)(files) - like("boids", 5)(files) < like("boids", 5, stat="std")(files)
    assert all(hour_32000("social", split, h)(files) < like("social", h)(files)
               for split in ("test", "val") for h in (5, 40))


def test_the_short_horizon_curriculum_is_better_where_results_md_says_so_and_only_there():
    files = results_files()
    cell = lambda swarm, tag, seed, split, h: curric(swarm, tag, seed, split, h)(files)
    for swarm in ("social", "chaser"):                              # better at both horizons, both splits
        assert all(cell(swarm, "4-2-2-1", 0, split, h) < cell(swarm, "2-1-1-2", 0, split, h)
                   for split in ("val", "test") for h in (5, 40)), swarm
    assert cell("boids", "4-2-2-1", 0, "val", 5) < cell("boids", "2-1-1-2", 0, "val", 5)
    assert cell("boids", "4-2-2-1", 1, "val", 5) > cell("boids", "2-1-1-2", 1, "val", 5)   # within the seeds' spread
    text = read("RESULTS.md")
    bold_lower = re.findall(r"^\| Boids, seed 1 \| \*\*", text, flags=re.M)
    assert bold_lower, "the row of seed 1 marks the 2 1 1 2 curriculum as the lower one"


def test_the_like_for_like_cells_below_the_papers_are_those_results_md_counts():
    files = results_files()
    below = [(row, steps) for row, sim in LIKE_SWARMS for steps in (5, 40)
             if like(row, steps)(files) < paper1(CONTEXT, sim, steps)(files)]
    assert below == LIKE_BEATEN


def test_each_like_for_like_seed_alone_is_below_the_paper_in_the_cells_results_md_counts():
    files = results_files()
    assert at("like-for-like", "seeds")(files) == list(LIKE_SEEDS)
    for k in range(len(LIKE_SEEDS)):
        below = [(row, steps) for row, sim in LIKE_SWARMS for steps in (5, 40)
                 if like_seeds(row, steps)[k](files) < paper1(CONTEXT, sim, steps)(files)]
        assert below == LIKE_BEATEN, f"seed {LIKE_SEEDS[k]}"


def robot_cell(name, swarm, table, metric, column):
    """A robots.py table's cell: the row of `metric` in `table` of the swarm of `swarm` robots."""
    def cell(files):
        return next(row for row in files[name]["tables"][str(swarm)][table] if row["metric"] == metric)[column]
    return Figure(f"results/{name}.json {swarm} robots, {table}: {metric}, {column}", cell)


ROBOTS_TABLE, SWARM_TABLE, TEST_TABLE = robots.ROBOTS_TABLE, robots.SWARM_TABLE, robots.TEST_TABLE


def mixed(how, N, K, table, metric, column):
    return robot_cell(f"robots/{how}_{N}_{K}", N, table, metric, column)


def mixed_label(how, K):
    return f"{K} newcomers" if how == "augment" else f"{K} replaced"


def mixed_row(how, N, K):
    """A row of RESULTS.md's augment table: N, K, four per-robot metrics by group, the swarm's time to
    goal without and with SwarmNet's robots, and the test's energy under the rules alone and with them."""
    per_robot = [mixed(how, N, K, ROBOTS_TABLE, metric, column) for metric in
                 ("speed", "turn rate", "nearest neighbour", "robot contacts") for column in ("rules' robots", "SwarmNet's")]
    return [N, K, *per_robot, *[mixed(how, N, K, SWARM_TABLE, "time to goal", column)
                                for column in ("original", mixed_label(how, K))],
            *[mixed(how, N, K, TEST_TABLE, row, "energy") for row in ("the rules alone", mixed_label(how, K))]]


def mixed_all(row, column):
    """The test's `row` (None: SwarmNet's robots) of every augment and replace swarm."""
    return [mixed(how, N, K, TEST_TABLE, row or mixed_label(how, K), column) for how, N, K in MIXED]


CONTACT_RATIOS = [ratio(mixed(how, N, K, ROBOTS_TABLE, "robot contacts", "SwarmNet's"),
                        mixed(how, N, K, ROBOTS_TABLE, "robot contacts", "rules' robots")) for how, N, K in MIXED]
TIME_GAPS = [Figure(f"{how} {N} {K}: |time to goal with - without|", lambda files, how=how, N=N, K=K: abs(
    mixed(how, N, K, SWARM_TABLE, "time to goal", "original")(files)
    - mixed(how, N, K, SWARM_TABLE, "time to goal", mixed_label(how, K))(files))) for how, N, K in MIXED]


def clone_test(row):
    return robot_cell("robots/clone", 5, TEST_TABLE, row, "energy")


RESULTS_MD["## Augmenting a swarm"] = [
    ("The paper's Fig. 2 names", [2, 16000, 0, 100, 1, 10]),
    *[(f"| {N}, {K} {'joining' if how == 'augment' else 'taken over'} |", mixed_row(how, N, K)) for how, N, K in MIXED],
    ("*Episode 0 of the 5 + 2 swarm", [0, 5, 2]),
    ("**What it shows.**", [
        least("SwarmNet's energies", mixed_all(None, "energy")),
        most("SwarmNet's energies", mixed_all(None, "energy")),
        least("the rules alone's energies", mixed_all("the rules alone", "energy")),
        most("the rules alone's energies", mixed_all("the rules alone", "energy")),
        most("SwarmNet's p-values", mixed_all(None, "p-value")), 999,
        least("the rules alone's p-values", mixed_all("the rules alone", "p-value")),
        most("the rules alone's p-values", mixed_all("the rules alone", "p-value")),
        most("SwarmNet's robot contacts over the rules'", CONTACT_RATIOS), 10, 5,
        most("the gaps in time to goal", TIME_GAPS), 5, 100,
        clone_test("clone"), clone_test("the rules, other starts"), clone_test("clone, radius 10"), 10]),
]



def dagger(model, metric, column="clone"):
    return robot_cell(f"robots/dagger/{model}", 5, "clone", metric, column)


def commanded_inside(model):
    """Per cent of the clone's obstacle contacts where the point SwarmNet asked for was inside it."""
    def share(files):
        causes = files[f"robots/dagger/{model}"]["obstacle contact causes"]["5"]
        return 100 * causes["commanded inside"] / causes["contacts"]
    return Figure(f"results/robots/dagger/{model}.json: per cent of obstacle contacts commanded inside", share)


def dagger_error(model, steps, convention="ours"):
    return at(f"robots/dagger/{model}_eval", f"horizons.{steps}.{convention}.swarmnet")


def dagger_row(model):
    """A row of the DAgger table: the clone's four figures, then 5 / 40 steps in each convention."""
    return [dagger(model, "obstacle contacts"), commanded_inside(model), dagger(model, "goal reached"),
            dagger(model, "robot contacts"),
            *[dagger_error(model, steps, convention) for convention in ("ours", "authors") for steps in (5, 40)]]


RESULTS_MD["## The clone's obstacle contacts: DAgger"] = [
    ("Our Boids variant: 1,000 episodes", [1000, 800, 0, 300, 2, 2, 3, 4, 1, 2, 3, 100, 5, 1, 100, 5, 40]),
    ("| the original rules |", [dagger("m0", metric, "original") for metric in
                                ("obstacle contacts", "goal reached", "robot contacts")]),
    ("| trained on the demonstrations |", dagger_row("m0")),
    ("| + fine-tuned on them (control) |", dagger_row("c1")),
    ("| + the rules' own windows, round 1 (control) |", [1, *dagger_row("o1")]),
    ("| + DAgger, round 1 |", [1, *dagger_row("m1")]),
    ("| + fine-tuned twice (control) |", dagger_row("c2")),
    ("| + the rules' own windows, round 2 (control) |", [2, *dagger_row("o2")]),
    ("| + DAgger, round 2 |", [2, *dagger_row("m2")]),
    ("| + the rules' own windows, round 3 (control) |", [3, *dagger_row("o3")]),
    ("| + DAgger, round 3 |", [3, *dagger_row("m3")]),
    ("**What it shows.**", [
        dagger("m0", "obstacle contacts"), dagger("m3", "obstacle contacts"),
        ratio(dagger("m3", "obstacle contacts"), dagger("m3", "obstacle contacts", "original")),
        dagger("m3", "obstacle contacts", "original"), dagger("o3", "obstacle contacts"), dagger("c2", "obstacle contacts"),
        dagger("m2", "obstacle contacts"), commanded_inside("m3"), commanded_inside("m0"),
        dagger_error("m0", 5), dagger_error("m3", 5), 5, dagger_error("m0", 40), dagger_error("m3", 40), 40,
        dagger_error("o3", 5), dagger_error("o3", 40), 40, dagger("m3", "robot contacts"),
        dagger("m3", "robot contacts", "original")]),
]


def recipe(model):
    return f"recipe_{model}"


def recipe_row(model):
    """dagger_row with the obstacle contacts on seed 1's and on seed 3's starts."""
    return [dagger(recipe(model), "obstacle contacts"), dagger(recipe(f"{model}_seed3"), "obstacle contacts"),
            *dagger_row(recipe(model))[1:]]


def pooled(model, column="clone"):
    """The obstacle contacts per episode over both seeds of starts (100 episodes each)."""
    seeds = [dagger(recipe(model), "obstacle contacts", column),
             dagger(recipe(f"{model}_seed3"), "obstacle contacts", column)]
    return Figure(f"the mean of {[f.what for f in seeds]}", lambda files: sum(f(files) for f in seeds) / 2)


# Each row's label and the numbers it holds.
RECIPE_LABELS = {"r0": ("the one-hour model", []), "c1": ("+ fine-tuned on the demonstrations (control)", []),
                 "c2": ("+ fine-tuned twice (control)", []), "c3": ("+ fine-tuned 3 times (control)", [3]),
                 "c4": ("+ fine-tuned 4 times (control)", [4]),
                 **{f"r{k}": (f"+ DAgger, round {k}", [k]) for k in (1, 2, 3, 4)}}
RESULTS_MD["### DAgger on the one-hour model"] = [
    ("The one-hour model of our variant", [5000, 4000, 0, 100, 1, 100, 3, 1, 500]),
    ("| model | obstacle contacts, seed 1 / seed 3 |", [1, 3]),
    ("| the original rules |", [dagger(recipe("r0"), "obstacle contacts", "original"),
                                dagger(recipe("r0_seed3"), "obstacle contacts", "original"),
                                *[dagger(recipe("r0"), metric, "original") for metric in ("goal reached", "robot contacts")]]),
    *[(f"| {RECIPE_LABELS[m][0]} |", RECIPE_LABELS[m][1] + recipe_row(m)) for m in RECIPE_DAGGER],
    ("**What it shows.**", [
        dagger(recipe("r0"), "obstacle contacts"), dagger("m0", "obstacle contacts"), 1000, commanded_inside(recipe("r0")),
        dagger(recipe("r4"), "obstacle contacts"), dagger(recipe("r4_seed3"), "obstacle contacts"),
        dagger(recipe("r0"), "obstacle contacts", "original"), dagger(recipe("r0_seed3"), "obstacle contacts", "original"),
        pooled("r4"), pooled("r0", "original"), 200, dagger(recipe("r3"), "obstacle contacts"), 1,
        dagger(recipe("c4"), "obstacle contacts"), dagger(recipe("c4_seed3"), "obstacle contacts"), pooled("c4"), 200,
        ratio(pooled("c4"), pooled("r0", "original")), 1000, dagger(recipe("r4"), "robot contacts"),
        dagger(recipe("c4"), "robot contacts"), dagger(recipe("r0"), "robot contacts", "original"),
        dagger(recipe("r0"), "robot contacts"), 5, dagger_error(recipe("r0"), 5), dagger_error(recipe("r4"), 5),
        dagger_error(recipe("c4"), 5)]),
]


def test_dagger_on_the_one_hour_model_says_in_words_what_its_files_hold():
    """RESULTS.md: after four rounds DAgger is within twice the original's over both seeds of starts,
    and below the control of as many fine-tunings; round 3 is above round 2 on seed 1's starts;
    prediction gains with every fine-tuning; every swarm reaches the goal."""
    files = results_files()
    contacts = lambda model: dagger(recipe(model), "obstacle contacts")(files)
    assert pooled("r4")(files) < pooled("c4")(files) < 2 * pooled("r0", "original")(files)
    assert pooled("c3")(files) > 2 * pooled("r0", "original")(files)
    assert contacts("r3") > contacts("r2")
    for chain in (("r0", "r1", "r2", "r3", "r4"), ("r0", "c1", "c2", "c3", "c4")):
        errors = [dagger_error(recipe(m), 5)(files) for m in chain]
        assert errors == sorted(errors, reverse=True), chain
    assert all(dagger(recipe(m), "goal reached")(files) == 1 for m in RECIPE_DAGGER)


# The README and docs/experiments.md quote running times and a ratio of conventions beside
# RESULTS.md's: (page, how the paragraph begins, its numbers in order).
QUOTED_ELSEWHERE = [
    ("README.md", "`--scale tiny|small|hour|paper` (small)", [
        1, 1, 2, in_two_workers(TABLE1_SEED1_TIME), ex.SCALES["hour"].episodes / ex.SCALES["small"].episodes, 50000,
        paper_scale_hours("table1")]),
    ("README.md", "W is the paper's 7 for every model", [
        7, 5, ratio(t1("boids", CONTEXT, 40), t1("boids", CONTEXT, 40, convention="ours")), 40, 5]),
    ("docs/experiments.md", "`--scale small` is what this machine runs", [
        trainings("table1", {0}), in_two_workers(TABLE1_SEED1_TIME), trainings("table2", {0}),
        in_two_workers(TABLE2_SEED), *[paper_scale_hours(name) for name in ("table1", "table2", "samples", "sizes")]]),
    ("docs/experiments.md", "Measured: seeds 1 and 2 of Table II", [
        1, 2, trainings("table2", {1, 2}), trained("table2", {1, 2}), wall("table2"), TABLE2_CORE_USE,
        1, trainings("table1", {1}), TABLE1_SEED1_TIME, wall("table1"), TABLE1_SEED1_RAN,
        0, ratio(trained("table1", {0}), TABLE1_SEED1_TIME), ratio(trained("table2", {0}), TABLE2_SEED),
        trainings("table1", {0}), trained("table1", {0}), trainings("samples"), trained("samples"),
        trainings("sizes"), in_minutes(trained("sizes")), in_minutes(wall("sizes")), 40]),
]


def blocks(page):
    """The page's headings, paragraphs and table rows, in order: (the text as written, the text
    whose numbers count: without code blocks, inline code and link targets)."""
    page = re.sub(r"^```.*?^```", "", page, flags=re.S | re.M)
    found, paragraph = [], []
    for line in page.splitlines() + [""]:
        if not line.strip() or line.startswith(("|", "#")):
            if paragraph:
                found.append(" ".join(paragraph))
                paragraph = []
            if line.strip():
                found.append(line)
        else:
            paragraph.append(line.strip())
    return [(text, re.sub(r"\]\([^)]*\)", "]", re.sub(r"`[^`]*`", "", text))) for text in found]


def sections(page):
    """{heading: [(text, counted text) of each block with a number]}, in order."""
    found, heading = {}, None
    for text, counted in blocks(page):
        if text.startswith("#"):
            heading = text
            found[heading] = []
        elif NUMBER.search(counted):
            found[heading].append((text, counted))
    return found


def figure_agrees(shown, value):
    """`agrees`, for a time too: 4h08m is counted in minutes and 88m31s in seconds; `value` in seconds."""
    time = TIME.fullmatch(shown)
    if time is None:
        return agrees(shown, value)
    big, unit, small = time.groups()
    return agrees(str(int(big) * 60 + int(small)), value / (60 if unit == "h" else 1))


def check_block(where, counted, figures, files):
    """Every number of the block `counted` against `figures`: a list of failures, empty if it agrees."""
    shown = NUMBER.findall(counted)
    if len(shown) != len(figures):
        return [f"{where}: {len(shown)} numbers {shown}, {len(figures)} expected"]
    failures = []
    for text, figure in zip(shown, figures):
        for each in figure if isinstance(figure, tuple) else (figure,):
            value = each(files) if isinstance(each, Figure) else each
            if not figure_agrees(text, value):
                what = each.what if isinstance(each, Figure) else "a parameter of the run"
                failures.append(f"{where}: says {text}, {what} is {value:.6g}")
    return failures


def read(page):
    with open(os.path.join(ROOT, page), encoding="utf-8") as f:
        return f.read()


def results_md_failures(page, heading, spec=None, name="RESULTS.md"):
    """What is wrong with the section of the text `page` (RESULTS.md's, or `name`'s with its `spec`)
    whose heading begins `heading`: a block with numbers the spec does not list (or lists in another
    order), or a number that is not its figure."""
    spec = RESULTS_MD if spec is None else spec
    headings = [h for h in sections(page) if h.startswith(heading)]
    if len(headings) != 1:
        return [f"{name}: expected one heading beginning '{heading}', found {headings}"]
    found, expected = sections(page)[headings[0]], spec[heading]
    if len(found) != len(expected) or any(not text.startswith(begins)
                                          for (text, _), (begins, _) in zip(found, expected)):
        return [f"{heading}: its blocks with numbers begin {[text[:40] for text, _ in found]}; "
                f"the spec lists {[begins for begins, _ in expected]}"]
    return [failure for (text, counted), (begins, figures) in zip(found, expected)
            for failure in check_block(f"{name}, {heading} '{begins}'", counted, figures, results_files())]


def quoted_elsewhere_failures(text, page, begins, figures):
    found = [counted for block, counted in blocks(text) if block.startswith(begins)]
    if len(found) != 1:
        return [f"{page}: expected one paragraph beginning '{begins}', found {len(found)}"]
    return check_block(f"{page} '{begins}'", found[0], figures, results_files())


@pytest.mark.parametrize("heading", RESULTS_MD)
def test_every_number_of_a_results_md_section_is_its_files_figure_or_a_parameter(heading):
    failures = results_md_failures(read("RESULTS.md"), heading)
    assert not failures, "\n".join(failures)


def test_every_section_of_results_md_is_checked():
    headings = list(sections(read("RESULTS.md")))
    assert all(sum(h.startswith(begins) for begins in RESULTS_MD) == 1 for h in headings), headings


@pytest.mark.parametrize("page, begins, figures", QUOTED_ELSEWHERE,
                         ids=[f"{p} {b[:30]}" for p, b, _ in QUOTED_ELSEWHERE])
def test_the_running_times_the_readme_and_docs_quote_are_the_files(page, begins, figures):
    failures = quoted_elsewhere_failures(read(page), page, begins, figures)
    assert not failures, "\n".join(failures)


# Negative controls: figures the files contradict (each the kind of slip a figure copied by hand
# makes: rounded twice, the wrong sum, a truncated second), and a figure added without its source.
WRONG = [
    ("RESULTS.md", "Seed 0's 6 trainings took 53m43s", "Seed 0's 6 trainings took 97m35s"),
    ("RESULTS.md", "by 46% and 35%\nat 5 steps", "by 46% and 36%\nat 5 steps"),
    ("RESULTS.md", "cell is 26 to 38 times below", "cell is 28 to 39 times below"),
    ("RESULTS.md", "(at 5 steps they are\nwithin 2%)", "(at 5 steps they are\nwithin 1%)"),
    ("RESULTS.md", "| 0.302 / 8.61 |", "| 0.303 / 8.61 |"),
    ("RESULTS.md", "| 0.329 / 5.14 |", "| 0.330 / 5.14 |"),
    ("RESULTS.md", "| 0.366 / 4.86 |", "| 0.366 / 4.87 |"),
    ("RESULTS.md", "7 to 40 agents is 0.79 to 0.88 times", "7 to 40 agents is 0.80 to 0.88 times"),
    ("RESULTS.md", "39m13s of wall time", "39m12s of wall time"),
    ("RESULTS.md", "2.40 at 40 steps, where", "2.40 at 40 steps (212 on its own test episodes), where"),
    ("RESULTS.md", "\n\n![error against swarm size", "\n\nAn unlisted 0.25.\n\n![error against swarm size"),
    ("RESULTS.md", "**0.0563 ± 0.0017** (0.0152)", "**0.0564 ± 0.0017** (0.0152)"),
    ("RESULTS.md", "lowers the error 4.1 times at 5 steps", "lowers the error 4.2 times at 5 steps"),
    ("RESULTS.md", "The 16 trainings took 2h12m", "The 16 trainings took 2h11m"),
    ("RESULTS.md", "but higher at 40 (2.8 and 1.7 times)", "but higher at 40 (2.9 and 1.7 times)"),
    ("RESULTS.md", "here, 13,526 of the 132,500 predicted", "here, 13,527 of the 132,500 predicted"),
    ("docs/experiments.md", "Table II's 6 about 11", "Table II's 6 about 12"),
    ("docs/experiments.md", "took 2.8 and 2.4\ntimes longer", "took 2.8 and 2.2\ntimes longer"),
    ("README.md", "Table\nI in about 46 minutes", "Table\nI in about 45 minutes"),
    ("RESULTS.md", "from 48.0 to 1.18 per", "from 48.0 to 1.17 per"),
    ("RESULTS.md", "| 0.0257 ± 0.00061 |", "| 0.0258 ± 0.00061 |"),
    ("docs/clone_swarms.md", "| 8,350 / 6,085 / 2,921 |", "| 8,350 / 6,085 / 2,922 |"),
    ("docs/clone_swarms.md", "(the clone\nwithin 3% of it", "(the clone\nwithin 4% of it"),
    ("docs/clone_swarms.md", "| 6.55 | 9.35 | 3.40 |", "| 6.55 | 9.36 | 3.40 |"),
    ("docs/clone_swarms.md", "are within 4.4% of the", "are within 5% of the"),
]


@pytest.mark.parametrize("page, right, wrong", WRONG, ids=[w[:40] for _, _, w in WRONG])
def test_a_wrong_figure_is_caught(page, right, wrong):
    text = read(page)
    assert text.count(right) == 1, right
    text = text.replace(right, wrong)
    if page == "RESULTS.md":
        failures = [f for heading in RESULTS_MD for f in results_md_failures(text, heading)]
    elif page == "docs/clone_swarms.md":
        failures = [f for heading in DOCS_CLONE for f in results_md_failures(text, heading, DOCS_CLONE, page)]
    else:
        failures = [f for p, begins, figures in QUOTED_ELSEWHERE if p == page
                    for f in quoted_elsewhere_failures(text, p, begins, figures)]
    assert failures, wrong


# ---- what RESULTS.md says in words: the orderings hold in the files, seed by seed -----------------

def test_table1_swarmnet_context_is_the_best_of_the_four_in_every_column_for_each_seed():
    rows = results_files()["table1"]["rows"]
    for variant in rows:
        for simulator, models in rows[variant].items():
            for convention in ("ours", "authors"):
                for steps in ("5", "40"):
                    by_model = {m: models[m][convention][steps]["values"] for m in ("nri", "lstm", NO_CONTEXT, CONTEXT)}
                    for seed, value in enumerate(by_model[CONTEXT]):
                        assert value <= min(v[seed] for v in by_model.values()), \
                            (variant, simulator, convention, steps, seed)
    for simulator in ("boids", "social"):                          # context matters most at 40 steps
        gain = {steps: ratio(t1(simulator, NO_CONTEXT, steps), t1(simulator, CONTEXT, steps))(results_files())
                for steps in (5, 40)}
        assert gain[40] > gain[5] > 1, simulator


def test_table2_context_never_hurts_conv1d_moves_less_than_a_std_and_swarmnet_is_the_best_rung():
    rows = results_files()["table2"]["rows"]
    for convention in ("ours", "authors"):
        for steps in ("5", "40"):
            cells = {m: rows[m][convention][steps] for m in RUNGS}
            for seed in range(len(results_files()["table2"]["seeds"])):
                values = {m: cell["values"][seed] for m, cell in cells.items()}
                assert min(values, key=values.get) == CONTEXT, (convention, steps, seed)
                assert values["decoder-context"] < values["decoder"]
                assert values["decoder-conv-context"] < values["decoder-conv"]
                assert values["nri"] > max(values["decoder-context"], values["decoder-conv-context"])
    at40 = {m: rows[m]["authors"]["40"] for m in RUNGS}
    for without, with_conv in (("decoder", "decoder-conv"), ("decoder-context", "decoder-conv-context")):
        assert abs(at40[without]["mean"] - at40[with_conv]["mean"]) < min(at40[without]["std"], at40[with_conv]["std"])
    assert at40["decoder-conv-context"]["mean"] < at40["decoder-context"]["mean"]
    assert max(at40, key=lambda m: at40[m]["std"]) == "nri"         # NRI varies most between seeds


def test_samples_more_demonstrations_lower_every_horizon_and_each_doubling_more_at_40():
    rows = results_files()["samples"]["rows"]
    counts = sorted(rows, key=int)
    for steps in ("1", "5", "10", "20", "40"):
        errors = [rows[n]["authors"][steps]["mean"] for n in counts]
        assert errors == sorted(errors, reverse=True), steps
    errors = [rows[n]["authors"]["40"]["mean"] for n in counts]
    falls = [1 - b / a for a, b in zip(errors, errors[1:])]
    assert falls == sorted(falls), falls


def test_sizes_the_five_step_error_grows_with_size_and_the_fine_tuned_five_agent_model_leads():
    files = results_files()
    five_steps = [sizes("single", n, 5)(files) for n in SIZES]
    assert five_steps == sorted(five_steps)
    for n in LARGER:
        tuned = sizes("single_tuned", n, 40)(files)
        assert tuned < sizes("single", n, 40)(files)
        assert sizes("single_tuned", n, 5)(files) < sizes("single", n, 5)(files)
        assert tuned < min(sizes("mix", n, 40)(files), sizes("mix_tuned", n, 40)(files)), n


def test_the_readmes_two_conventions_are_about_the_same_at_5_steps_on_boids():
    files = results_files()
    assert abs(t1("boids", CONTEXT, 5)(files) / t1("boids", CONTEXT, 5, convention="ours")(files) - 1) < 0.05


def test_the_helbing_diagnosis_says_in_words_what_its_file_holds():
    """RESULTS.md: 4 times the episodes is the best training at every horizon, the paper's widths
    help too, and the other three changes leave every 5- to 40-step error higher, on average."""
    rows = results_files()["helbing"]["rows"]
    mean = lambda row, steps: rows[row]["authors"][str(steps)]["mean"]
    trained = [row for row, *_ in ex.HELBING_ROWS]
    for steps in (1, 5, 10, 20, 40):
        assert min(trained, key=lambda row: mean(row, steps)) == "data-4x"
        assert mean("wider", steps) < mean("default", steps)
    for row in ("epochs-at-1", "readout-change", "no-input-noise"):
        assert all(mean(row, steps) > mean("default", steps) for steps in (5, 10, 20, 40)), row
    for dt in ex.HELBING_DTS:                          # a smaller dt: lower at 1 and 5 steps, higher at 40
        row = f"swarmnet-dt{dt}"
        assert mean(row, 1) < mean("default", 1)
        assert mean(row, 5) < mean("default", 5) and mean(row, 40) > mean("default", 40) > mean("data-4x", 40)


def test_the_figures_say_in_words_what_their_file_holds():
    """RESULTS.md: the predictions move with the obstacle by half to three quarters of the truth's
    move; the 1,000-demonstration model is inside obstacles about twice as often as the truth; on
    the chaser SwarmNet is nearer the truth than NRI, on average and at the last step."""
    rows = results_files()["figures"]["rows"]
    for shift, moved in rows["fig6"]["shifts"].items():
        if shift != "0":
            assert 0.5 <= moved["prediction_moved"]["mean"] / moved["truth_moved"] <= 0.75, shift
    fig8 = rows["fig8"]
    assert 1.8 < fig8["predicted"]["agent_steps"]["mean"] / fig8["truth"]["agent_steps"]["mean"] < 2.3
    for key in ("error", "last_step"):
        assert rows["fig10"]["swarmnet"][key]["mean"] < rows["fig10"]["nri"][key]["mean"]


def test_dagger_says_in_words_what_its_files_hold():
    """RESULTS.md: every DAgger clone reaches the goal in every episode; after two rounds DAgger is
    below the control at 5 and 40 steps, after one above it at 40; the contacts fall round by round
    and are below the control's at every round."""
    files = results_files()
    error = lambda model, steps: dagger_error(model, steps)(files)
    contacts = lambda model: dagger(model, "obstacle contacts")(files)
    assert all(dagger(model, "goal reached")(files) == 1 for model in ("m1", "m2", "m3"))
    assert error("m2", 5) < error("c2", 5) and error("m2", 40) < error("c2", 40)
    assert error("m1", 40) > error("c1", 40)
    assert contacts("m0") > contacts("m1") > contacts("m2") > contacts("m3")
    assert contacts("m1") < contacts("c1") and contacts("m2") < contacts("c2")
    # As many windows of the rules' own run: more contacts than DAgger at every round, better prediction.
    assert all(contacts(f"o{k}") > 3 * contacts(f"m{k}") for k in (1, 2, 3))
    assert all(error("o3", steps) < error("m3", steps) for steps in (5, 40))
    assert all(dagger(f"o{k}", "goal reached")(files) == 1 for k in (1, 2, 3))


def test_the_dagger_table_of_docs_clone_swarms_is_results_md_s():
    """docs/clone_swarms.md shows RESULTS.md's DAgger table row for row, so the check above covers it."""
    def table(text):
        start = text.index("| model | obstacle contacts | commanded inside")
        return text[start:text.index("\n\n", start)]
    assert table(read("docs/clone_swarms.md")) == table(read("RESULTS.md"))


# ---- docs/clone_swarms.md's Boids clone, number by number -------------------------------------------
# The one-hour model and its fourth round of DAgger: results/robots/recipe/ and dagger/recipe_r4.

CLONE_METRICS = ("goal reached", "time to goal", "robot contacts", "contacts en route", "obstacle contacts",
                 "polarisation", "nearest neighbour", "speed", "turn rate", "saturated")
RADII = (80, 40, 20, 10, 5)
ROBOT_SIZES = (3, 5, 10, 20)
CLONE_RUNS = ("clone",) + tuple(f"clone, radius {r}" for r in RADII)     # the radius file's tables


def clone_cell(name, metric, column="clone", swarm=5, table="clone"):
    """A cell of results/robots/`name`.json's clone table (the model's, unless `table` names a radius)."""
    return robot_cell(f"robots/{name}", swarm, table, metric, column)


def recipe_eval(model, path):
    return at(f"robots/recipe/{model}_eval", path)


def clone_row(metric):
    """The Boids clone table's row: the original, then clone and W1 of the clone, of `--command
    velocity` and of DAgger's fourth round (the unit 0 to 1 of polarisation is written in the row)."""
    runs = ("recipe/clone", "recipe/clone_velocity", "dagger/recipe_r4")
    return [0, 1] * (metric == "polarisation") + [clone_cell("recipe/clone", metric, "original")] + [
        clone_cell(name, metric, column) for name in runs for column in ("clone", "W1")]


def sizes_row(metric):
    return [clone_cell(name, metric, column, swarm=n) for n in ROBOT_SIZES
            for name, column in (("recipe/sizes", "clone"), ("recipe/dagger_r4_sizes", "clone"),
                                 ("recipe/sizes", "original"))]


def radius_row(metric):
    return [clone_cell("recipe/radius", metric, "original")] + [
        clone_cell(name, metric, table=run) for run in CLONE_RUNS
        for name in ("recipe/radius", "recipe/dagger_r4_radius")]


def size_ratios(metric, name, column="clone"):
    """`metric` of `name`'s clones over the original's, at each swarm size."""
    return [ratio(clone_cell(name, metric, column, swarm=n), clone_cell("recipe/sizes", metric, "original", swarm=n))
            for n in ROBOT_SIZES]


def size_change(name, change=rise):
    """Per cent by which `name`'s clones' time to goal is above the original's (or below it, with
    `change=fall`), at each size."""
    return [change(swarm_of(n, SIZED, "time to goal", "original"), swarm_of(n, name, "time to goal"))
            for n in ROBOT_SIZES]


CLONE, VELOCITY, DAGGER_R4 = "recipe/clone", "recipe/clone_velocity", "dagger/recipe_r4"
SIZED, SIZED_R4, RADIUS, RADIUS_R4 = "recipe/sizes", "recipe/dagger_r4_sizes", "recipe/radius", "recipe/dagger_r4_radius"
NEAREST = "breakdown.by_obstacle_approach"
INSIDE = "breakdown.inside_obstacles"


def imitation(name, row, column="energy", swarm=5):
    """A cell of the two-sample test's table of results/robots/`name`.json."""
    return clone_cell(name, row, column, swarm=swarm, table=TEST_TABLE)


def radius(name, metric, r, column="clone"):
    return clone_cell(name, metric, column, table=f"clone, radius {r}")


def swarm_of(n, name, metric, column="clone"):
    return clone_cell(name, metric, column, swarm=n)


def abs_of(figure):
    return Figure(f"|{figure.what}|", lambda files: abs(figure(files)))


DAGGER_SOONER = size_change(SIZED_R4, fall)
DOCS_CLONE = {
    "## A Boids clone": [
        ("The one-hour model on our variant", [5000, 0, 500, recipe_eval("model", "horizons.5.ours.swarmnet"), 5,
                                               recipe_eval("model", "horizons.40.ours.swarmnet"), 40, 100, 5, 100, 1]),
        ("Means over the episodes", [1]),
        ("| metric (unit) |", [4]),
        *[(f"| {metric} (", clone_row(metric)) for metric in CLONE_METRICS],
        ("![the Boids clone", [100]),
        ("([animated]", [100, *[clone_cell(CLONE, "time to goal", column) for column in ("clone", "original", "W1")],
                         clone_cell(CLONE, "speed"), clone_cell(CLONE, "speed", "original"),
                         *[per(clone_cell(CLONE, "saturated", column), 100) for column in ("clone", "original")]]),
        ("* its robots are more in line", [
            *[clone_cell(CLONE, metric, column) for metric in ("polarisation", "turn rate", "nearest neighbour",
                                                             "robot contacts", "contacts en route", "obstacle contacts")
              for column in ("clone", "original")],
            40, recipe_eval("model", f"{NEAREST}.0.swarmnet"), recipe_eval("model", f"{NEAREST}.3.swarmnet"), 40,
            recipe_eval("model", f"{INSIDE}.predicted")]),
        ("After four rounds of DAgger", [
            *[clone_cell(DAGGER_R4, "obstacle contacts", column) for column in ("clone", "original")], 3,
            *[clone_cell(f"{DAGGER_R4}_seed3", "obstacle contacts", column) for column in ("clone", "original")],
            *[clone_cell(DAGGER_R4, metric, column) for metric in ("nearest neighbour", "robot contacts", "contacts en route")
              for column in ("clone", "original")],
            *[clone_cell(DAGGER_R4, metric) for metric in ("time to goal", "polarisation", "turn rate")],
            40, recipe_eval("dagger_r4", f"{INSIDE}.predicted"), recipe_eval("model", f"{INSIDE}.predicted"),
            *[figure for h in (5, 40) for figure in (recipe_eval("dagger_r4", f"horizons.{h}.ours.swarmnet"), h)],
            imitation(CLONE, "clone"), imitation(DAGGER_R4, "clone"), imitation(CLONE, "the rules, other starts"),
            (imitation(CLONE, "clone", "p-value"), imitation(DAGGER_R4, "clone", "p-value")), 999]),
        ("`--command velocity` does about as well", [clone_cell(VELOCITY, "obstacle contacts"),
                                                     per(clone_cell(VELOCITY, "saturated"), 100)]),
    ],
    "## Other swarm sizes": [
        ("The same two models, trained on 5 agents", [5, 3, 10, 20, 100]),
        ("| metric: clone / after DAgger / original |", list(ROBOT_SIZES)),
        *[(f"| {metric} |", sizes_row(metric)) for metric in CLONE_METRICS],
        ("At every size both clones", [
            most("the clone's time off the original's", [abs_of(f) for f in size_change(SIZED)]),
            least("DAgger's time before the original's", DAGGER_SOONER),
            most("DAgger's time before the original's", DAGGER_SOONER),
            size_ratios("robot contacts", SIZED)[0], 3, size_ratios("robot contacts", SIZED)[-1], 20,
            swarm_of(20, SIZED, "polarisation"), swarm_of(20, SIZED, "polarisation", "original"), 20,
            *[swarm_of(n, SIZED, "obstacle contacts", column) for column in ("clone", "original") for n in (3, 20)],
            *[swarm_of(n, SIZED_R4, "obstacle contacts") for n in (3, 20)],
            most("DAgger's obstacle contacts over the original's", size_ratios("obstacle contacts", SIZED_R4)),
            size_ratios("robot contacts", SIZED_R4)[0], 3, size_ratios("robot contacts", SIZED_R4)[-1], 20,
            swarm_of(20, SIZED_R4, "polarisation"), swarm_of(20, SIZED, "polarisation", "original"), 20]),
    ],
    "## Decentralised, as the sensing radius shrinks": [
        ("| metric: clone / after DAgger |", list(RADII)),
        *[(f"| {metric} |", radius_row(metric)) for metric in CLONE_METRICS],
        ("Seeing only its neighbourhood", [
            5, 12.5, scaled(radius(RADIUS, "goal reached", 5), 100, "of 100"), 100, 5,
            radius(RADIUS, "time to goal", 5), radius(RADIUS_R4, "time to goal", 5),
            clone_cell(RADIUS, "time to goal", "original"), 20,
            *[figure for metric in ("robot contacts", "polarisation", "nearest neighbour", "turn rate") for figure in (
                clone_cell(RADIUS, metric), radius(RADIUS, metric, 5), clone_cell(RADIUS, metric, "original"))],
            radius(RADIUS, "obstacle contacts", 20), 20, clone_cell(RADIUS, "obstacle contacts"),
            radius(RADIUS, "obstacle contacts", 10), 10, radius(RADIUS, "obstacle contacts", 5), 5,
            per(radius(RADIUS, "saturated", 5), 100), per(clone_cell(RADIUS, "saturated"), 100),
            *[figure for r in (20, 10, 5) for figure in (radius(RADIUS_R4, "obstacle contacts", r), r)],
            clone_cell(RADIUS_R4, "obstacle contacts"), 20, 80]),
        ("The [two-sample test]", [
            tuple(imitation(name, run, "p-value") for name in (RADIUS, RADIUS_R4) for run in CLONE_RUNS),
            imitation(RADIUS, "clone"), imitation(RADIUS, "clone, radius 10"), 10, imitation(RADIUS, "clone, radius 5"), 5,
            imitation(RADIUS_R4, "clone"), imitation(RADIUS_R4, "clone, radius 20"), 20,
            tuple(imitation(RADIUS_R4, f"clone, radius {r}") for r in (10, 5)), 10, 5]),
    ],
}


CHASER_METRICS = ("robot contacts", "polarisation", "nearest neighbour", "speed", "turn rate", "saturated")
CHASER_CLONE, CHASE_GRAPH, EVERY_PAIR = "chaser/clone", "chaser/chase_graph", "chaser/every_pair"


def chaser_row(metric, runs):
    """A chaser clone table's row: the original, then the clone and its W1 of each run."""
    return [0, 1] * (metric == "polarisation") + [clone_cell(runs[0], metric, "original")] + [
        clone_cell(name, metric, column) for name in runs for column in ("clone", "W1")]


def chaser_change(metric):
    """Per cent by which the chase-graph clone's mean of `metric` is off the original's, unsigned."""
    return abs_of(rise(clone_cell(CHASE_GRAPH, metric, "original"), clone_cell(CHASE_GRAPH, metric)))


DOCS_CLONE["## A chaser clone"] = [
    ("Our chaser variant", [20, 1000]),
    ("| metric (5 robots) |", [5]),
    *[(f"| {metric} (", chaser_row(metric, (CHASER_CLONE,))) for metric in CHASER_METRICS],
    ("![the chaser clone", [100]),
    ("Both swarms settle", [
        per(clone_cell(CHASER_CLONE, "saturated", "original"), 100), clone_cell(CHASER_CLONE, "speed", "original"),
        clone_cell(CHASER_CLONE, "speed"), per(clone_cell(CHASER_CLONE, "saturated"), 100),
        *[clone_cell(CHASER_CLONE, metric, column) for metric in ("nearest neighbour", "robot contacts")
          for column in ("clone", "original")],
        imitation(CHASER_CLONE, "clone"), imitation(CHASER_CLONE, "clone", "p-value"), 20,
        imitation(CHASER_CLONE, "the rules, other starts"), imitation(CHASER_CLONE, "the rules, other starts", "p-value"),
        at("robots/chaser/model_eval", "episodes"),
        *[figure for h in (5, 40) for figure in (at("robots/chaser/model_eval", f"horizons.{h}.ours.swarmnet"), h)],
        *[at("robots/chaser/model_eval", f"horizons.{h}.ours.copy_last") for h in (5, 40)], 40]),
    ("**Given the chase graph.**", [0, 20]),
    ("| metric (5 robots) |", [5]),
    *[(f"| {metric} (", chaser_row(metric, (CHASE_GRAPH, EVERY_PAIR))) for metric in CHASER_METRICS],
    ("Knowing who chases whom", [
        most("the chase-graph clone's four means off the original's",
             [chaser_change(m) for m in ("polarisation", "nearest neighbour", "speed", "turn rate")]),
        rise(clone_cell(CHASE_GRAPH, "robot contacts", "original"), clone_cell(CHASE_GRAPH, "robot contacts")),
        fall(clone_cell(CHASE_GRAPH, "saturated", "original"), clone_cell(CHASE_GRAPH, "saturated")),
        rise(clone_cell(EVERY_PAIR, "nearest neighbour", "original"), clone_cell(EVERY_PAIR, "nearest neighbour")),
        fall(clone_cell(EVERY_PAIR, "turn rate", "original"), clone_cell(EVERY_PAIR, "turn rate")),
        imitation(CHASE_GRAPH, "clone"), imitation(CHASE_GRAPH, "clone", "p-value"),
        imitation(EVERY_PAIR, "clone"), imitation(EVERY_PAIR, "clone", "p-value"),
        imitation(EVERY_PAIR, "the rules, other starts"), imitation(EVERY_PAIR, "the rules, other starts", "p-value")]),
]


@pytest.mark.parametrize("heading", DOCS_CLONE)
def test_every_number_of_the_clones_in_docs_clone_swarms_is_its_files_figure(heading):
    failures = results_md_failures(read("docs/clone_swarms.md"), heading, DOCS_CLONE, "docs/clone_swarms.md")
    assert not failures, "\n".join(failures)


def test_the_chaser_clone_page_says_in_words_what_its_files_hold():
    """docs/clone_swarms.md: our chaser's clone is slower than the original, less saturated, on a
    tighter ring with more contacts, told apart by the energy test, which also tells the rules
    from other starts apart there (not on Boids); given the chase graph, the
    clone has the smaller W1 on every metric but the saturated share and is not told apart (p above
    0.05); given every pair, it has about a third of the contacts and is told apart less than the
    rules from other starts."""
    files = results_files()
    cell = lambda figure: figure(files)
    for metric, lower in (("speed", True), ("saturated", True), ("nearest neighbour", True), ("robot contacts", False)):
        assert (cell(clone_cell(CHASER_CLONE, metric)) < cell(clone_cell(CHASER_CLONE, metric, "original"))) == lower
    assert cell(imitation(CHASER_CLONE, "clone", "p-value")) < 0.05
    calibration = lambda name: cell(imitation(name, "the rules, other starts", "p-value"))
    assert calibration(CHASER_CLONE) < 0.05 < calibration(CLONE)     # a small p says less on the chaser
    smaller = [m for m in CHASER_METRICS if cell(clone_cell(CHASE_GRAPH, m, "W1")) < cell(clone_cell(EVERY_PAIR, m, "W1"))]
    assert smaller == [m for m in CHASER_METRICS if m != "saturated"]
    assert cell(imitation(CHASE_GRAPH, "clone", "p-value")) > 0.05
    third = cell(ratio(clone_cell(EVERY_PAIR, "robot contacts"), clone_cell(EVERY_PAIR, "robot contacts", "original")))
    assert 0.3 < third < 0.4
    assert cell(imitation(EVERY_PAIR, "clone")) < cell(imitation(EVERY_PAIR, "the rules, other starts"))


def test_the_boids_clone_page_says_in_words_what_its_files_hold():
    """docs/clone_swarms.md: the clone brushes the obstacle six times as often as the original and
    has nearly twice its contacts, the truth is never inside the obstacle; after DAgger it brushes
    it less than the original, with the smaller W1 on seven of ten metrics and its turn rate as
    before; at every size DAgger lowers the obstacle contacts and both clones reach every goal;
    decentralised, no clone is later than the original, and the obstacle contacts fall to radius 20
    and then rise, at the wheels' limit three times as often at radius 5; the clone is least told
    apart at radius 10, DAgger's centralised."""
    files = results_files()
    cell = lambda figure: figure(files)
    over_original = lambda metric: cell(ratio(clone_cell(CLONE, metric), clone_cell(CLONE, metric, "original")))
    assert 5.5 < over_original("obstacle contacts") < 6.5 and 1.8 < over_original("robot contacts") < 2
    assert cell(recipe_eval("model", f"{INSIDE}.truth")) == 0
    assert cell(clone_cell(DAGGER_R4, "obstacle contacts")) < cell(clone_cell(DAGGER_R4, "obstacle contacts", "original"))
    assert sum(cell(clone_cell(DAGGER_R4, m, "W1")) < cell(clone_cell(CLONE, m, "W1")) for m in CLONE_METRICS) == 7
    assert abs(cell(ratio(clone_cell(DAGGER_R4, "turn rate"), clone_cell(CLONE, "turn rate"))) - 1) < 0.05
    for metric in ("obstacle contacts", "saturated"):
        assert cell(clone_cell(VELOCITY, metric)) > cell(clone_cell(CLONE, metric))
    for n in ROBOT_SIZES:
        assert cell(swarm_of(n, SIZED, "goal reached")) == cell(swarm_of(n, SIZED_R4, "goal reached")) == 1
        assert cell(swarm_of(n, SIZED_R4, "obstacle contacts")) < cell(swarm_of(n, SIZED, "obstacle contacts"))
        assert cell(swarm_of(n, SIZED_R4, "polarisation")) > cell(swarm_of(n, SIZED, "polarisation", "original"))
    for name in (RADIUS, RADIUS_R4):
        contacts = lambda r: cell(radius(name, "obstacle contacts", r))
        original_time = cell(clone_cell(name, "time to goal", "original"))
        assert all(cell(radius(name, "time to goal", r)) <= original_time for r in RADII)
        assert contacts(20) < cell(clone_cell(name, "obstacle contacts")) < contacts(10) < contacts(5)
    assert 2.5 < cell(ratio(radius(RADIUS, "saturated", 5), clone_cell(RADIUS, "saturated"))) < 3.5
    energies = {name: [cell(imitation(name, run)) for run in CLONE_RUNS] for name in (RADIUS, RADIUS_R4)}
    assert min(energies[RADIUS]) == energies[RADIUS][-2] < energies[RADIUS][0]            # radius 10
    assert energies[RADIUS_R4][0] == min(energies[RADIUS_R4])                            # centralised
