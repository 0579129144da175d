"""experiments.py at its tiny scale: every experiment runs end to end, writes finite numbers and
every row, reads back what it made, adds seeds, resumes an interrupted training, and refuses bad
arguments before any work. (The real runs are not tests; their numbers are in RESULTS.md.)"""
import json
import math
import os
import platform
import shutil
import subprocess

import numpy as np
import pytest

import experiments as ex
import paper
import swarmnet as sn

quiet = lambda text: None


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("results"))
    for name in ex.EXPERIMENTS:
        ex.run(name, "tiny", 1, out, log=quiet)
    return out


def numbers(tree):
    """Every number in a nested JSON value."""
    if isinstance(tree, dict):
        return [n for v in tree.values() for n in numbers(v)]
    if isinstance(tree, list):
        return [n for v in tree for n in numbers(v)]
    return [tree] if isinstance(tree, (int, float)) and not isinstance(tree, bool) else []


def test_every_experiment_writes_its_json_with_finite_numbers_and_its_markdown_with_every_row(tiny):
    for name in ex.EXPERIMENTS:
        with open(os.path.join(tiny, f"{name}.json")) as f:
            record = json.load(f)
        for key in ("experiment", "scale", "seeds", "rows", "commands", "environment", "wall_seconds_this_run", "training_seconds",
                    "default_config", "models"):
            assert key in record, (name, key)
        assert record["experiment"] == name and record["scale"] == "tiny" and record["seeds"] == [0]
        values = numbers(record["rows"])
        assert values and all(math.isfinite(v) for v in values), name
        assert all(c.split("(")[0] in ("experiments.make_data", "experiments.train_model", "experiments.evaluate_model",
                                       "experiments.evaluate_on_sizes", "experiments.measure_walls")
                   for c in record["commands"])
        assert record["environment"]["numpy"] and record["environment"]["cpus"] >= 1
        with open(os.path.join(tiny, f"{name}.md")) as f:
            page = f.read()
        rows = {"table1": [ex.NAMES[m] for m in ("nri", "lstm", "swarmnet-no-context", "swarmnet", "copy_last",
                                                 "constant_velocity")],
                "table2": [ex.NAMES[m] for m in list(paper.TABLE2) + ["copy_last", "constant_velocity"]],
                "samples": [f"{n:,}" for n in ex.SCALES["tiny"].samples], "sizes": list(ex.SIZE_ROWS.values()),
                "chaser": list(ex.CHASER_ROWS.values()) + [ex.NAMES[m] for m in ex.BASELINE_ROWS],
                "helbing": [what for _, what, *_ in ex.HELBING_ROWS] + [ex.NAMES[m] for m in ex.BASELINE_ROWS]
                + [f"Table I's training on data of a state every {dt} s" for dt in ex.HELBING_DTS],
                "like-for-like": list(ex.LIKE_ROWS.values()) + [f"Helbing: {ex.NAMES[m]}" for m in ex.BASELINE_ROWS],
                "figures": [ex.shift_label(s) for s in ex.SHIFTS] + list(ex.FIG8_ROWS.values())
                + list(ex.FIG10_ROWS.values())}[name]
        tables = {"table1": 4, "table2": 2, "samples": 2, "sizes": 2, "chaser": 4, "helbing": 2, "like-for-like": 4,
                  "figures": 1}[name]
        for row in rows:
            assert page.count(f"| {row} |") == tables, (name, row)
        assert f"python experiments.py {name} --scale tiny --seeds 1" in page


def test_table1_covers_both_variants_every_simulator_and_both_horizons_with_the_papers_numbers(tiny):
    with open(os.path.join(tiny, "table1.json")) as f:
        rows = json.load(f)["rows"]
    assert set(rows) == {"authors", "ours"}
    for variant in rows:
        assert set(rows[variant]) == {"boids", "social", "chaser"}
        for simulator, methods in rows[variant].items():
            assert set(methods) == {"nri", "lstm", "swarmnet-no-context", "swarmnet", "copy_last", "constant_velocity"}
            assert set(methods["swarmnet"]["authors"]) == {"5", "40"}
    # chaser has no context: its SwarmNet without context is the same model, as in the paper
    assert rows["authors"]["chaser"]["swarmnet-no-context"] == rows["authors"]["chaser"]["swarmnet"]
    with open(os.path.join(tiny, "table1.md")) as f:
        page = f.read()
    assert "(0.2338 ± 0.0024)" in page and "(126.3 ± 3.5)" in page      # the paper's cells, like for like


def test_chaser_trains_one_swarmnet_on_the_chase_graph_and_one_on_every_pair_of_the_same_episodes(tiny):
    import episodes as ep
    with open(os.path.join(tiny, "chaser.json")) as f:
        record = json.load(f)
    work = os.path.join(tiny, "work", "tiny")
    chase, pairs = (ep.load(os.path.join(work, f"chaser-authors{graph}-20-seed0.npz")) for graph in ("-chase", ""))
    assert (chase["states"] == pairs["states"]).all() and chase["edge_type"].shape == (20, 5, 5)
    assert ((chase["edge_type"] > 0).sum(axis=1) == 1).all() and pairs["edge_type"].shape == (5, 5)
    for variant in ("authors", "ours"):
        rows = record["rows"][variant]
        assert set(rows) == {*ex.CHASER_ROWS, *ex.BASELINE_ROWS}
        assert rows["swarmnet-chase"]["ours"]["5"] != rows["swarmnet-all-pairs"]["ours"]["5"]
    with open(os.path.join(tiny, "chaser.md")) as f:
        page = f.read()
    assert page.count("(0.0152 ± 0.0002)") == 1 and page.count("(3.691 ± 0.042)") == 1   # like for like only


def test_like_for_like_trains_swarmnet_on_each_swarm_of_both_variants_the_chaser_on_both_graphs(tiny):
    with open(os.path.join(tiny, "like-for-like.json")) as f:
        record = json.load(f)
    assert set(record["rows"]) == {*ex.LIKE_ROWS, *[f"ours-{row}" for row in ex.LIKE_ROWS]}
    assert set(record["models"]) == {"swarmnet"}
    data = [c for c in record["commands"] if c.startswith("experiments.make_data")]
    assert sorted("'authors'" in c for c in data) == [False] * 4 + [True] * 4     # each variant's four files
    graphs = [c for c in data if "chaser" in c]
    assert len(graphs) == 4 and sum("graph='chase'" in c for c in graphs) == 2
    assert record["rows"]["ours-boids"] != record["rows"]["boids"]
    with open(os.path.join(tiny, "like-for-like.md")) as f:
        page = f.read()
    assert "| Helbing | " in page and "(3.691 ± 0.042)" in page                    # the paper's cells, once each
    assert page.count("(0.0317 ± 0.0019)") == 1 and page.count("(0.2338 ± 0.0024)") == 1
    every_pair = [line for line in page.splitlines() if line.startswith("| Chaser, given every agent pair |")]
    assert len(every_pair) == 4 and not any("(" in line for line in every_pair)   # the paper's chaser knew its graph
    assert ex.SCALES["hour"].episodes == 20 * ex.SCALES["small"].episodes


def test_helbing_changes_one_thing_per_training_and_measures_all_on_one_fresh_test_file():
    steps, plan = ex.helbing_steps("w", ex.SCALES["small"], 1)
    trainings = {s.out: s for s in steps if s.kind == "train"}
    evals = {s.args["model"]: s.args["data"] for s in steps if s.kind == "eval"}
    assert len(trainings) == len(ex.HELBING_ROWS) + len(ex.HELBING_DTS) == len(plan) - 1   # and the walls
    tests = {dt: next(s.out for s in steps if s.kind == "data" and s.args.get("dt", 0.3) == dt and s.args["seed"] == 1)
             for dt in (0.3, *ex.HELBING_DTS)}
    for model, test in evals.items():                              # each measured on the test file of its dt
        dt = next((d for d in ex.HELBING_DTS if f"-dt{d}-" in model), 0.3)
        assert test == tests[dt] and (dt == 0.3) == ("-dt" not in test)
    default = next(s for s in trainings.values() if s.args["changes"] == () and s.args["epochs"] == (2, 1, 1, 2)
                   and "1000" in s.args["data"][0])
    table1, _ = ex.table1_steps("w", ex.SCALES["small"], 1)
    assert default.out in {s.out for s in table1}                  # Table I's own checkpoint
    for s in trainings.values():                                   # each differs from it in one thing
        differences = [key for key in ("data", "epochs", "changes") if s.args[key] != default.args[key]]
        assert len(differences) == (0 if s is default else 1), (s.out, differences)


def test_the_walls_share_of_the_acceleration_is_nothing_in_the_arena_and_much_at_a_wall(tmp_path):
    import episodes as ep
    import sims
    data = sims.simulate("social", 3, agents=5, seed=1, variant="authors")
    ex.measure_walls(str(tmp_path / "walls.json"), _saved(tmp_path, "arena.npz", data))
    with open(tmp_path / "walls.json") as f:
        inside = json.load(f)
    assert inside["agent_steps"] == 3 * data["states"].shape[1] * 5 and inside["above_1%"] == 0
    states = data["states"].copy()
    agent = int(np.flatnonzero(np.asarray(data["node_kind"]) == ep.AGENT)[0])
    states[:, :, agent, :2] = [99.0, 0.0]                          # the negative control: one agent at a wall
    ex.measure_walls(str(tmp_path / "walls.json"), _saved(tmp_path, "wall.npz", {**data, "states": states}))
    with open(tmp_path / "walls.json") as f:
        at_wall = json.load(f)
    assert at_wall["above_1%"] >= 0.19 and at_wall["mean"] > 100 * inside["mean"]


def _saved(folder, name, data):
    import episodes as ep
    path = str(folder / name)
    ep.save(path, data)
    return path


def test_samples_measures_every_size_on_one_test_file_and_draws_the_figure(tiny):
    with open(os.path.join(tiny, "samples.json")) as f:
        record = json.load(f)
    assert set(record["rows"]) == {str(n) for n in ex.SCALES["tiny"].samples}
    for row in record["rows"].values():
        assert set(row["ours"]) == {str(h) for h in ex.SAMPLE_HORIZONS}
    steps, _ = ex.samples_steps(os.path.join(tiny, "work", "tiny"), ex.SCALES["tiny"], 1)
    evaluations = [s for s in steps if s.kind == "eval"]
    assert [s.command for s in steps] == record["commands"]
    assert len(evaluations) == len(ex.SCALES["tiny"].samples) and len({s.args["data"] for s in evaluations}) == 1
    with open(os.path.join(tiny, "samples.png"), "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_sizes_fine_tunes_only_the_node_decoder_and_read_out_on_each_larger_size(tiny):
    with open(os.path.join(tiny, "sizes.json")) as f:
        rows = json.load(f)["rows"]
    sizes = [str(n) for n in ex.SCALES["tiny"].sizes]
    assert list(rows["single"]) == list(rows["mix"]) == sizes
    assert list(rows["single_tuned"]) == list(rows["mix_tuned"]) == [n for n in sizes if int(n) > 5]
    work = os.path.join(tiny, "work", "tiny")
    tuned = [f for f in os.listdir(work) if f.endswith("__tuned7.npz")]
    assert len(tuned) == 2
    for name in tuned:
        after = sn.load_checkpoint(os.path.join(work, name))
        before = sn.load_checkpoint(os.path.join(work, name.replace("__tuned7", "")))
        assert after.info["data_meta"]["agents"] == 7
        for weight, value in before.params.items():
            assert (value == after.params[weight]).all() != (sn.weight_group(weight) in ("node", "out")), weight
    assert os.path.exists(os.path.join(tiny, "sizes.png"))


FIGURES = ("figures-fig6.png", "figures-fig8.png", "figures-fig10.png")


def test_figures_draws_each_picture_from_one_command_reading_back_the_other_experiments_checkpoints(tiny, tmp_path,
                                                                                                      capsys):
    copy = shutil.copytree(tiny, tmp_path / "results", copy_function=shutil.copy2)
    for name in FIGURES:
        os.remove(os.path.join(copy, name))
    assert ex.main(["figures", "--scale", "tiny", "--out", str(copy)]) == 0
    assert capsys.readouterr().out.count("already made: read back") == 4          # nothing trained again
    for name in FIGURES:
        with open(os.path.join(copy, name), "rb") as f:
            picture = f.read()
        assert picture[:8] == b"\x89PNG\r\n\x1a\n" and len(picture) > 10_000, name
    with open(os.path.join(copy, "figures.md")) as f:
        page = f.read()
    assert all(f"]({name})" in page for name in FIGURES)


def test_figures_steps_are_the_other_experiments_own_steps():
    scale = ex.SCALES["small"]
    steps, plan = ex.figures_steps("w", scale, 2)
    theirs = {s.out: s for make in (ex.table1_steps, ex.samples_steps, ex.chaser_steps)
              for s in make("w", scale, 2)[0]}
    assert all(s.out in theirs and s.command == theirs[s.out].command for s in steps)   # shared files
    trainings = [s for s in steps if s.kind == "train"]
    assert len(trainings) == 4 * 2 and len(steps) == len({s.out for s in steps})
    boids, fig6 = plan["fig6"]
    assert boids.endswith("boids-authors-1000-seed0.npz") and len(fig6) == 2
    test, demonstrations, fig8 = plan["fig8"]
    assert demonstrations == 1000 and all("boids-authors-1250-seed0__swarmnet" in p for p in fig8)
    assert test.endswith("boids-authors-500-seed1.npz")                    # the samples experiment's test file
    chase, pairs, swarmnet, nri = plan["fig10"]
    assert chase.endswith("chaser-authors-chase-1000-seed0.npz") and pairs.endswith("chaser-authors-1000-seed0.npz")
    assert all(("types", 2) in theirs[p].args["changes"] and theirs[p].args["arch"] == "nri" for p in nri)
    assert all(theirs[p].args["data"] == [chase] and theirs[p].args["arch"] == "swarmnet" for p in swarmnet)


def test_obstacle_crossings_count_the_agent_steps_inside_a_disc_and_not_those_outside():
    import numpy as np
    import evaluation
    x = np.arange(-20.0, 21.0)                                             # 41 steps
    through = np.stack([x, np.zeros_like(x)], axis=-1)                     # along y = 0, through the centre
    beside = np.stack([x, np.full_like(x, 9.0)], axis=-1)                  # along y = 9, outside a radius of 8
    paths = np.stack([through, beside])[:, :, None]                        # (E=2, P=41, A=1, 2)
    disc = np.zeros((2, 41, 1, 2))                                         # one obstacle at the origin
    assert evaluation.obstacle_crossings(paths, disc, 8.0) == {"agent_steps": 15, "episodes": 1,
                                                               "of_agent_steps": 82, "of_episodes": 2}   # |x| < 8
    # the negative controls: a radius that reaches y = 9 counts the path beside it too; a disc moved away, none
    assert evaluation.obstacle_crossings(paths, disc, 9.5)["agent_steps"] == 19 + 7
    assert evaluation.obstacle_crossings(paths, disc + [0.0, 50.0], 8.0)["agent_steps"] == 0


def test_figure6_moves_only_the_obstacle_in_the_models_windows_and_the_simulator_moves_the_truth(tiny, monkeypatch):
    import numpy as np
    import baselines as bl
    import episodes as ep
    import evaluation
    _, plan = ex.figures_steps(os.path.join(tiny, "work", "tiny"), ex.SCALES["tiny"], 1)
    data, model = ep.load(plan["fig6"][0]), sn.load_checkpoint(plan["fig6"][1][0], bl.KINDS)
    W, states = model.config.window, data["states"]
    episode = ex.in_the_way_first(data, range(len(states)), 1, W - 1)[0]
    assert evaluation.obstacle_in_the_way(data, episode, W - 1)
    shifts = np.stack([ex.SHIFTS, np.zeros(len(ex.SHIFTS))], axis=1)
    moved = evaluation.moved_obstacle(data, episode, shifts, W)
    seen, rollout = [], sn.rollout_forward
    monkeypatch.setattr(sn, "rollout_forward", lambda window, *a, **k: seen.append(window) or rollout(window, *a, **k))
    evaluation.predict_episodes(model, moved, np.arange(len(shifts)))
    windows = np.concatenate(seen)                                         # (S, W, N, 4): what the model read
    obstacle = sn.node_kinds(data)[episode] == ep.OBSTACLE
    assert (windows[0] == states[episode, :W]).all()                       # the first as recorded
    moved_by = windows - windows[:1]
    assert (moved_by[:, :, ~obstacle] == 0).all() and (moved_by[:, :, obstacle, 1:] == 0).all()
    assert np.allclose(moved_by[:, :, obstacle, 0], np.array(ex.SHIFTS)[:, None, None])
    agents = sn.node_kinds(data)[episode] == ep.AGENT
    truths = moved["states"][:, W:, agents]                                # (S, P, A, 4)
    for i in range(len(shifts)):
        for j in range(i):
            assert np.abs(truths[i] - truths[j]).max() > 1.0, (i, j)       # the obstacle really moved them
    # the control: with the obstacle as recorded the truth is the file's own, continued by its simulator
    assert np.allclose(truths[0, :10], states[episode, W:W + 10][:, agents], atol=1e-3)


def test_a_second_run_reads_everything_back_and_more_seeds_add_only_the_missing_trainings(tiny, tmp_path):
    tiny = shutil.copytree(tiny, tmp_path / "results", copy_function=shutil.copy2)   # the fixture stays one seed's
    logs = []
    before = {f: os.path.getmtime(os.path.join(tiny, "work", "tiny", f))
              for f in os.listdir(os.path.join(tiny, "work", "tiny")) if f.endswith(".npz")}
    with open(os.path.join(tiny, "table2.json")) as f:
        first = json.load(f)["rows"]
    again = ex.run("table2", "tiny", 1, tiny, log=logs.append)
    assert sum("already made" in line for line in logs) == len(paper.TABLE2)   # the evaluations: no training needed
    assert json.loads(json.dumps(again["rows"])) == first
    logs.clear()
    two = ex.run("table2", "tiny", 2, tiny, log=logs.append)
    assert sum("already made" in line for line in logs) == len(paper.TABLE2)   # seed 0's evaluations
    after = {f: os.path.getmtime(os.path.join(tiny, "work", "tiny", f)) for f in before}
    assert after == before
    assert two["seeds"] == [0, 1] and two["rows"]["swarmnet"]["ours"][5]["std"] is not None
    assert two["rows"]["swarmnet"]["ours"][5]["values"][0] == first["swarmnet"]["ours"]["5"]["values"][0]


def test_a_run_whose_checkpoints_and_data_are_gone_collects_from_the_json_files_it_kept(tiny, tmp_path):
    kept = shutil.copytree(tiny, tmp_path / "results", ignore=shutil.ignore_patterns("*.npz"))   # what git holds
    with open(os.path.join(tiny, "like-for-like.json")) as f:
        first = json.load(f)
    logs = []
    again = ex.run("like-for-like", "tiny", 1, str(kept), log=logs.append)
    assert not [f for f in os.listdir(os.path.join(kept, "work", "tiny")) if f.endswith(".npz")]   # nothing made again
    assert json.loads(json.dumps(again["rows"])) == first["rows"]
    assert again["training_seconds"] == first["training_seconds"] and again["models"] == first["models"]
    # One more seed needs its data and trains only itself.
    commands = [line for line in ex.plan_commands("like-for-like", "tiny", 2, str(kept)) if not line.startswith("#")]
    trainings = [line for line in commands if "train_model(" in line]
    rows = len(ex.LIKE_ROWS) * len(ex.LIKE_VARIANTS)
    assert len(commands) == 3 * rows and len(trainings) == rows                     # data, train, eval
    assert all("seed=1," in line for line in trainings)
    # The figures read checkpoints themselves: theirs are trained again.
    figures = ex.plan_commands("figures", "tiny", 1, str(kept))
    assert any("train_model(" in line for line in figures) and any("make_data(" in line for line in figures)


def test_two_workers_give_the_same_numbers_and_run_each_step_after_the_steps_it_reads(tiny, tmp_path):
    logs = []
    record = ex.run("table2", "tiny", 1, str(tmp_path), log=logs.append, jobs=2)
    with open(os.path.join(tiny, "table2.json")) as f:
        alone = json.load(f)["rows"]
    for method, conventions in json.loads(json.dumps(record["rows"])).items():
        for convention, horizons in conventions.items():
            for h, stat in horizons.items():
                seed0 = alone[method][convention][h]["values"][0]   # (another test may add seed 1 there)
                assert stat["values"] == [pytest.approx(seed0, rel=1e-6)], (method, convention, h)
    assert record["jobs"] == 2
    steps, _ = ex.table2_steps(os.path.join(str(tmp_path), "work", "tiny"), ex.SCALES["tiny"], 1)
    position = lambda what, step: next(i for i, line in enumerate(logs) if f"] {what}" in line and
                                       line.split(": ", 1)[1].startswith(step.label + "  "))
    for i, step in enumerate(steps):
        assert os.path.exists(ex.step_log(step))
        for needed in (s for s in steps[:i] if s.out in step.needs):
            assert position("done in", needed) < position("start", step), (needed.label, step.label)
    assert "with 2 worker processes" in open(os.path.join(str(tmp_path), "table2.md")).read()


def test_an_evaluation_is_ready_once_its_own_training_is_done_and_goes_before_the_trainings(tmp_path):
    scale = ex.SCALES["tiny"]
    data = ex.data_step(str(tmp_path), "boids", "authors", scale.episodes, 0)
    first, second = (ex.train_step(str(tmp_path), "swarmnet", data.out, scale.episodes, seed, scale) for seed in (0, 1))
    evals = [ex.eval_step(train.out, data.out, ex.HORIZONS) for train in (first, second)]
    steps = [data, first, second, *evals]
    made_here = {s.out for s in steps}
    assert ex.ready_steps(steps, {}, made_here) == [data]
    assert ex.ready_steps(steps[1:], {data.out: 1}, made_here) == [first, second]
    # The first training is done and the second still runs: its evaluation starts, before any training.
    assert ex.ready_steps([evals[0], evals[1]], {data.out: 1, first.out: 1}, made_here) == [evals[0]]
    assert ex.ready_steps([second, *evals], {data.out: 1, first.out: 1}, made_here) == [evals[0], second]
    # A file that no step of this run makes is there already (the committed data of a collected run).
    assert ex.ready_steps([first], {}, {first.out}) == [first]


def test_a_failed_step_in_a_worker_stops_new_steps_keeps_the_finished_ones_and_says_which(tmp_path):
    good = ex.data_step(str(tmp_path), "boids", "authors", 4, 0)
    bad = ex.data_step(str(tmp_path), "boids", "authors", 4, 1)
    bad.args["episodes"] = 0
    waiting = [ex.data_step(str(tmp_path), "boids", "authors", 4000, seed) for seed in (2, 3, 4)]   # ready at once
    after = ex.train_step(str(tmp_path), "swarmnet", bad.out, 4, 0, ex.SCALES["tiny"])
    logs = []
    with pytest.raises(ex.ExperimentError, match="1 step.s. failed: 4 episodes of Boids .* rerun the same command"):
        ex.run_parallel("test", [bad, good, *waiting, after], 2, logs.append)
    assert os.path.exists(good.out) and not os.path.exists(bad.out) and not os.path.exists(after.out)
    assert sum(os.path.exists(step.out) for step in waiting) < len(waiting)   # not all started after the failure
    assert any("FAILED" in line for line in logs) and not any(after.label in line for line in logs)
    assert "episodes = 0: expected a whole number" in open(ex.step_log(bad)).read()   # the worker's own error


def test_the_workers_progress_is_reported_while_they_run_and_only_when_it_moves_on(tmp_path):
    scale = ex.SCALES["tiny"]
    data = ex.data_step(str(tmp_path), "boids", "authors", scale.episodes, 0)
    train = ex.train_step(str(tmp_path), "swarmnet", data.out, scale.episodes, 0, scale)
    logs = []
    ex.run_parallel("test", [data, train], 2, logs.append, report_every=0.05)
    progress = [line for line in logs if line.startswith(f"  running {train.label}: ")]
    assert progress, logs                                           # the training's own lines, relayed
    assert len(progress) == len(set(progress))                      # none repeated
    assert ex._finished(train.out) is True


def test_an_interrupted_training_is_resumed_to_its_end(tmp_path):
    scale = ex.SCALES["tiny"]
    data = ex.data_step(str(tmp_path), "boids", "authors", scale.episodes, 0)
    ex.run_step(data)
    longer = ex.dataclasses.replace(scale, horizons=(1, 3), epochs=(1, 1))
    train = ex.train_step(str(tmp_path), "swarmnet", data.out, scale.episodes, 0, longer)
    ex.train_model(train.out, **train.args, max_minutes=1e-9, log=quiet)   # stopped by its budget after one batch
    assert ex._finished(train.out) is False
    logs = []
    ex.run_step(train, logs.append)
    assert any("resuming" in line for line in logs) and ex._finished(train.out) is True


def test_a_plan_command_run_again_keeps_its_finished_training(tmp_path):
    """A scheduler that runs a plan's training command twice (a retried job) trains once: the
    second run keeps the checkpoint and its record, byte for byte, and says so."""
    scale = ex.SCALES["tiny"]
    data = ex.data_step(str(tmp_path), "boids", "authors", scale.episodes, 0)
    ex.run_step(data, log=quiet)
    train = ex.train_step(str(tmp_path), "swarmnet", data.out, scale.episodes, 0, scale)
    ex.train_model(train.out, **train.args, log=quiet)
    record = os.path.splitext(train.out)[0] + ".json"
    with open(train.out, "rb") as f, open(record, "rb") as g:
        trained = f.read(), g.read()
    logs = []
    model = ex.train_model(train.out, **train.args, log=logs.append)
    with open(train.out, "rb") as f, open(record, "rb") as g:
        assert (f.read(), g.read()) == trained
    assert logs == [f"  {train.out} is trained already: kept"]
    assert model.info["history"] == sn.load_checkpoint(train.out).info["history"]


def test_a_damaged_checkpoint_is_trained_afresh(tmp_path):
    scale = ex.SCALES["tiny"]
    data = ex.data_step(str(tmp_path), "boids", "authors", scale.episodes, 0)
    ex.run_step(data, log=quiet)
    train = ex.train_step(str(tmp_path), "swarmnet", data.out, scale.episodes, 0, scale)
    with open(train.out, "wb") as f:
        f.write(b"not a checkpoint")
    record = os.path.splitext(train.out)[0] + ".json"
    with open(record, "w") as f:                                   # the record of the training it replaces
        json.dump({"seconds": -1.0, "kind": "old", "model": "old"}, f)
    logs = []
    assert ex.run_step(train, logs.append)[1] is True
    assert any("cannot be read as a checkpoint: training it afresh" in line for line in logs)
    assert ex._finished(train.out) is True
    made = ex.training_record(train.out)
    assert made["kind"] == "swarmnet" and made["seconds"] >= 0     # the new training's, not the old record


def test_bad_arguments_are_refused_before_any_work(tmp_path, capsys):
    for argv, message in ((["table9"], "invalid choice: 'table9'"),
                          (["table1", "--scale", "huge"], "invalid choice: 'huge'")):
        with pytest.raises(SystemExit):
            ex.main(argv + ["--out", str(tmp_path)])
        assert message in capsys.readouterr().err
    for argv, message in ((["table1", "--seeds", "0"], "error: --seeds 0: expected a whole number"),
                          (["table1", "--jobs", "0"], "error: --jobs 0: expected a whole number")):
        assert ex.main(argv + ["--out", str(tmp_path)]) == 2
        assert message in capsys.readouterr().err
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert ex.main(["table2", "--scale", "tiny", "--out", str(blocker)]) == 2
    assert "experiments.py: error:" in capsys.readouterr().err
    with pytest.raises(ValueError, match=f"experiment 'x': expected one of {', '.join(ex.EXPERIMENTS)}$"):
        ex.run("x", "tiny", 1, str(tmp_path))
    assert not os.path.exists(tmp_path / "work")                  # nothing was made


def test_workers_and_plan_commands_keep_freed_memory_as_the_command_line_does(tmp_path):
    """Each in a fresh process, as the setting is process-wide: a training's temporaries fault in
    again every step without it (bench.faults_of_temporaries: about 6,000 faults a repeat)."""
    import bench
    with ex.worker_pool(1) as pool:
        worker = pool.submit(bench.faults_of_temporaries).result()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    plan = subprocess.run(["python", "-c", ex.PLAN_PREAMBLE + "print(bench.faults_of_temporaries())"], cwd=root,
                          check=True, capture_output=True, text=True).stdout
    plain = subprocess.run(["python", "-c", "import bench; print(bench.faults_of_temporaries())"], cwd=root,
                           check=True, capture_output=True, text=True).stdout
    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc: reuse_freed_memory() does nothing here")
    assert float(plain) > 1000                                     # the control: a process that did not ask
    assert worker < 100 and float(plan) < 100


def test_a_plan_run_by_a_plain_shell_loop_leaves_the_experiment_only_its_collecting(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PYTHONPATH", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    lines = ex.plan_commands("chaser", "tiny", 1, "results")
    assert [line for line in lines if line.startswith("#")] == ["# stage 1", "# stage 2", "# stage 3"]
    assert len(lines) == 3 + 3 * 4                                 # 4 data files, then 4 trainings, 4 evaluations
    for line in lines:                                             # one stage after another, a command at a time
        if not line.startswith("#"):
            subprocess.run(["bash", "-c", line], check=True, capture_output=True)
    made = []
    monkeypatch.setattr(ex, "MAKERS", {kind: lambda out, **args: made.append(out) for kind in ex.MAKERS})
    record = ex.run("chaser", "tiny", 1, "results", log=quiet)
    assert made == [] and math.isfinite(record["rows"]["authors"]["swarmnet-chase"]["authors"][5]["mean"])
    assert ex.plan_commands("chaser", "tiny", 1, "results")[0].startswith("# nothing to run")


def test_list_says_what_each_experiment_trains_at_each_scale(capsys):
    assert ex.main(["list"]) == 0
    text = capsys.readouterr().out
    for name in ex.EXPERIMENTS:
        assert f"{name}: " in text
    assert text.count("--scale paper") == len(ex.EXPERIMENTS)


def test_list_expects_the_time_of_each_scale_from_the_rates_the_small_runs_measured(tmp_path, capsys):
    out = str(tmp_path)
    assert ex.measured_rates(out) == {} and ex.expected_seconds([], {}) is None
    steps, _ = ex.table2_steps(os.path.join(out, "work", "small"), ex.SCALES["small"], 1)
    trainings = [s for s in steps if s.kind == "train"]
    record = {"scale": "small", "seeds": [0], "training_seconds": {os.path.basename(s.out): 100.0 for s in trainings}}
    with open(os.path.join(out, "table2.json"), "w") as f:
        json.dump(record, f)
    rates = ex.measured_rates(out)
    assert rates["nri"] == pytest.approx(next(s.work for s in trainings if s.args["arch"] == "nri") / 100.0)
    assert ex.expected_seconds(steps, rates) == pytest.approx(100.0 * len(trainings))
    paper, _ = ex.table2_steps(os.path.join(out, "work", "paper"), ex.SCALES["paper"], 1)
    ratio = sum(s.work for s in paper) / sum(s.work for s in steps)
    assert ex.expected_seconds(paper, rates) == pytest.approx(100.0 * len(trainings) * ratio)
    assert ex.main(["list", "--out", out]) == 0
    assert "h of training here" in capsys.readouterr().out
    swarmnet = next(s for s in trainings if s.args["arch"] == "swarmnet")   # Table I's own step too
    with open(os.path.join(out, "table1.json"), "w") as f:                 # ... which says it took 4 times longer
        json.dump({**record, "training_seconds": {os.path.basename(swarmnet.out): 400.0}}, f)
    assert ex.measured_rates(out)["swarmnet"] == pytest.approx(swarmnet.work / 400.0)   # counted once: table1's
