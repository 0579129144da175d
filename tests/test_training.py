"""Training, checkpoints, evaluation and the command line of swarmnet.py, on small data sets."""
import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import bench
import cli
import episodes as ep
import evaluation
import sims
import swarmnet as sn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK = sn.Config(conv=(8, 8, 8), edge=(16, 16), node=(16,), horizons=(1, 3), epochs=(2, 1),
                  batch=(64, 64), lr=(3e-3, 1e-3), weight_decay=1e-5)


@pytest.fixture(scope="module")
def boids():
    return ep.validate(sims.simulate("boids", 40, agents=3, steps=20, seed=3))


@pytest.fixture(scope="module")
def trained(boids, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "model.npz"
    lines = []
    model = sn.train(boids, QUICK, seed=5, out=str(out), log=lines.append)
    return model, out, lines


def quiet(*args, **kwargs):
    kwargs.setdefault("log", lambda text: None)
    return sn.train(*args, **kwargs)


# ---- windows and splits ----

def test_split_is_disjoint_covers_every_episode_and_follows_the_seed():
    split = sn.split_episodes(50, seed=1)
    together = np.concatenate(list(split.values()))
    assert sorted(together) == list(range(50))
    assert len(split["val"]) == len(split["test"]) == 5
    assert np.array_equal(sn.split_episodes(50, 1)["test"], split["test"])
    assert not np.array_equal(sn.split_episodes(50, 2)["test"], split["test"])
    with pytest.raises(ValueError, match="at least 3"):
        sn.split_episodes(2, 0)


def test_windows_are_gathered_lazily_and_match_slicing(rng=np.random.default_rng(0)):
    states = rng.standard_normal((4, 12, 3, 4))
    index = sn.window_index(np.array([1, 3]), steps=12, window=7, horizon=2)
    assert len(index) == 2 * (12 - 7 - 2 + 1)
    window, future = sn.gather(states, index[[0, -1]], 7, 2)
    e, t = index[-1]
    np.testing.assert_array_equal(window[1], states[e, t:t + 7])
    np.testing.assert_array_equal(future[1], states[e, t + 7:t + 9])


def test_scales_come_from_training_episodes_only(boids):
    train = np.arange(30)
    before = sn.measure_scales(boids, train)
    changed = dict(boids, states=boids["states"].copy())
    changed["states"][30:] *= 100                                  # the held-out episodes
    after = sn.measure_scales(changed, train)
    np.testing.assert_array_equal(before.std, after.std)
    assert before.skip == after.skip


# ---- training ----

def test_training_improves_on_the_copy_baseline_and_keeps_the_best(trained, boids):
    model, out, lines = trained
    history = model.info["history"]
    assert len(history) == sum(QUICK.epochs)
    # The returned weights are the best epoch's: they score the best validation score again.
    states, split = boids["states"], model.info["split"]
    val_index = np.random.default_rng([model.info["split_seed"], 1]).permutation(
        sn.window_index(np.array(split["val"]), 20, 7, 3))[:2048]
    again = sn.evaluate_windows(model, states, val_index, 3, sn.shape_groups(boids))
    assert again == pytest.approx(min(r["val"] for r in history), rel=1e-6)
    assert min(r["val"] for r in history) < history[0]["val"]     # and training did improve it
    assert all(p.dtype == np.float32 for p in model.params.values())     # float32 by default
    saved = sn.load_checkpoint(str(out))
    for name in model.params:
        np.testing.assert_array_equal(saved.params[name], model.params[name])
    test = np.array(model.info["split"]["test"])
    table = evaluation.evaluate(model, boids, test, (5,))
    row = table["horizons"][5]["ours"]
    assert row["swarmnet"] < row["copy_last"]                      # it learned something
    assert any("windows/s" in line and "left" in line and "val(3)" in line for line in lines)


def test_same_seed_gives_the_same_weights_and_another_seed_does_not(boids, trained):
    model = trained[0]
    again = quiet(boids, QUICK, seed=5)
    other = quiet(boids, dataclasses.replace(QUICK, epochs=(1, 1)), seed=6)
    for name in model.params:
        np.testing.assert_array_equal(again.params[name], model.params[name])
    assert not np.array_equal(other.params["out.W"], model.params["out.W"])


def test_stages_longer_than_the_episodes_are_left_out_with_a_note(boids):
    lines = []
    model = sn.train(boids, dataclasses.replace(QUICK, horizons=(1, 14), epochs=(1, 1)), log=lines.append)
    assert [r["horizon"] for r in model.info["history"]] == [1]      # 20 steps fit horizons up to 13
    assert "horizon 14 are left out" in lines[0]


def test_epoch_scale_multiplies_every_stage(boids):
    model = quiet(boids, QUICK, seed=0, epoch_scale=2.0)
    stages = [r["stage"] for r in model.info["history"]]
    assert stages == [1] * 4 + [2] * 2


def test_a_time_budget_ends_training_cleanly_with_a_checkpoint(boids, tmp_path):
    out = tmp_path / "m.npz"
    lines = []
    model = sn.train(boids, QUICK, seed=0, out=str(out), max_minutes=1e-6, log=lines.append)
    assert model.info["stopped_early"] and len(model.info["history"]) == 1
    assert any("budget" in line for line in lines)
    sn.load_checkpoint(str(out))


def test_non_finite_training_stops_with_a_message_and_keeps_the_last_good_checkpoint(boids, tmp_path, monkeypatch):
    out = tmp_path / "m.npz"
    real_update, calls = sn.adam_update, []

    def poisoned(params, grads, state, lr, *args):
        calls.append(1)
        real_update(params, grads, state, lr, *args)
        if len(calls) == 10:                                       # after the first epoch (7 batches)
            params["node.0.W"][0, 0] = np.nan
    monkeypatch.setattr(sn, "adam_update", poisoned)
    with pytest.raises(sn.TrainingError, match="non-finite .* last good epoch is kept"):
        quiet(boids, QUICK, seed=0, out=str(out))
    kept = sn.load_checkpoint(str(out))                            # loads: finite, complete
    assert all(np.isfinite(p).all() for p in kept.params.values())


def test_training_on_a_hand_written_file_of_agents_only(tmp_path):
    """Any file in the episode format trains, e.g. a tracker's recording with no goal or obstacle."""
    rng = np.random.default_rng(1)
    angle = rng.uniform(0, 2 * np.pi, (12, 1, 4)) + 0.2 * np.arange(16)[None, :, None]   # (E, T, N)
    states = np.stack([10 * np.cos(angle), 10 * np.sin(angle), -2 * np.sin(angle), 2 * np.cos(angle)], -1)
    path = tmp_path / "circles.npz"
    np.savez(path, states=states, node_kind=np.zeros(4, int), edge_type=ep.edge_types(np.zeros(4, int)), dt=0.2)
    data = ep.load(str(path))
    model = quiet(data, QUICK, seed=0)
    table = evaluation.evaluate(model, data, np.arange(12), (3,))
    assert np.isfinite(table["horizons"][3]["ours"]["swarmnet"])


# ---- checkpoints ----

def test_checkpoint_errors_say_what_is_wrong(trained, tmp_path):
    model, out, _ = trained
    with pytest.raises(sn.CheckpointError, match="no such file"):
        sn.load_checkpoint(str(tmp_path / "missing.npz"))
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(sn.CheckpointError, match="not a readable"):
        sn.load_checkpoint(str(tmp_path / "junk.npz"))
    np.savez(tmp_path / "data.npz", states=np.zeros((1, 2, 1, 4)))
    with pytest.raises(sn.CheckpointError, match="not a SwarmNet checkpoint"):
        sn.load_checkpoint(str(tmp_path / "data.npz"))
    with np.load(out) as npz:
        arrays = dict(npz)
    for change, message in [(lambda a: a.pop("param/out.W"), "'out.W' is missing"),
                            (lambda a: a.update({"param/out.W": np.zeros((3, 4), np.float32)}), "shape"),
                            (lambda a: a.update({"param/node.0.b": np.full_like(a["param/node.0.b"], np.nan)}),
                             "non-finite"),
                            (lambda a: a.update({"config": np.array("{not json")}), "damaged configuration")]:
        broken = dict(arrays)
        change(broken)
        np.savez(tmp_path / "broken.npz", **broken)
        with pytest.raises(sn.CheckpointError, match=message):
            sn.load_checkpoint(str(tmp_path / "broken.npz"))


def test_a_failed_checkpoint_write_leaves_the_old_file(trained, tmp_path, monkeypatch):
    model, out, _ = trained
    target = tmp_path / "m.npz"
    sn.save_checkpoint(str(target), model)
    before = target.read_bytes()

    def crash(f, **arrays):
        f.write(b"half")
        raise OSError("disk full")
    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(OSError, match="disk full"):
        sn.save_checkpoint(str(target), model)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]      # no temporary file left


# ---- evaluation ----

def test_baselines_on_straight_lines_are_exact():
    """Constant velocity predicts straight motion perfectly; copying the last state costs exactly one
    natural skip at one step (every step changes the state by the same amount)."""
    t = np.arange(20)[None, :, None]
    states = np.stack(np.broadcast_arrays(3.0 * t * 0.5, -1.0 * t * 0.5, 3.0 + 0 * t, -1.0 + 0 * t), -1)
    states = np.broadcast_to(states, (4, 20, 2, 4)).astype(np.float32)
    data = {"states": states, "node_kind": np.zeros(2, int), "edge_type": ep.edge_types(np.zeros(2, int)), "dt": 0.5}
    model = sn.Model(sn.init_params(QUICK, np.random.default_rng(0)), QUICK,
                     sn.measure_scales(data, np.arange(4)))
    table = evaluation.evaluate(model, data, np.arange(4), (1, 5))
    assert table["horizons"][1]["ours"]["copy_last"] == pytest.approx(1.0)
    assert table["horizons"][5]["ours"]["copy_last"] == pytest.approx(np.mean(np.arange(1, 6) ** 2))
    assert table["horizons"][5]["ours"]["constant_velocity"] == pytest.approx(0.0, abs=1e-9)
    assert table["horizons"][5]["authors"]["constant_velocity"] == pytest.approx(0.0, abs=1e-9)
    assert table["horizons"][5]["windows"] == 4 * (20 - 7 - 5 + 1)
    text = evaluation.format_table(table, evaluation.PAPER_BOIDS)
    assert "copy last state" in text and "constant velocity" in text and "paper" in text


def test_evaluation_without_a_model_gives_the_same_baselines_and_no_swarmnet(trained, boids):
    test = np.array(trained[0].info["split"]["test"])
    alone, beside = (evaluation.evaluate(model, boids, test, (1, 5)) for model in (None, trained[0]))
    for horizon in (1, 5):
        for convention in ("ours", "authors"):
            row, full = alone["horizons"][horizon][convention], beside["horizons"][horizon][convention]
            assert set(row) == {"copy_last", "constant_velocity", "skip"} and "swarmnet" in full
            assert row == {name: full[name] for name in row}          # the same windows, the same sums
        assert alone["horizons"][horizon]["windows"] == beside["horizons"][horizon]["windows"]


def test_evaluation_refuses_a_horizon_longer_than_the_episodes(trained, boids):
    with pytest.raises(ValueError, match="at least 47 steps; these have 20"):
        evaluation.evaluate(trained[0], boids, np.arange(3), (40,))


def test_error_breakdown_adds_up_to_the_evaluation(trained, boids):
    model = trained[0]
    test = np.array(model.info["split"]["test"])
    b = evaluation.error_breakdown(model, boids, test, 5)
    assert b["swarmnet"] == pytest.approx(evaluation.evaluate(model, boids, test, (5,))["horizons"][5]["ours"]["swarmnet"], rel=1e-6)
    assert np.mean(list(b["by_component"].values())) == pytest.approx(b["swarmnet"])
    assert list(b["at_step"]) == [1, 2, 5] and 0.1 <= b["worst_tenth"] <= 1
    quarters = b["by_obstacle_approach"]
    assert sum(q["windows"] for q in quarters) == b["windows"]
    assert sum(q["windows"] * q["swarmnet"] for q in quarters) / b["windows"] == pytest.approx(b["swarmnet"])
    # The closest approaches again, another way: per step first, then the minimum over each window.
    states = boids["states"][test]                                     # (E', T, N, 4)
    agents = np.flatnonzero(boids["node_kind"] == ep.AGENT)
    obstacles = np.flatnonzero(boids["node_kind"] == ep.OBSTACLE)
    per_step = np.min([np.linalg.norm(states[:, :, a, :2] - states[:, :, o, :2], axis=-1)
                       for a in agents for o in obstacles], axis=0)    # (E', T)
    span = model.config.window + 5
    closest = np.sort([per_step[e, s:s + span].min() for e in range(len(test))
                       for s in range(states.shape[1] - span + 1)])
    assert quarters[0]["closest"][0] == pytest.approx(closest[0], rel=1e-5)
    assert quarters[-1]["closest"][1] == pytest.approx(closest[-1], rel=1e-5)
    # Agent-steps inside an obstacle, by hand over each window's 5 steps, where the obstacle rides on
    # agent 0 (so the truth has some): agent 0 at every step, and any other that comes as near.
    riding = dict(boids, states=boids["states"].copy())
    riding["states"][:, :, obstacles[0]] = riding["states"][:, :, agents[0]]
    b = evaluation.error_breakdown(model, riding, test, 5)
    radius = ep.meta_param(boids["meta"], "obstacle_radius", 1.0)
    states = riding["states"][test]
    inside = np.linalg.norm(states[:, :, agents, None, :2] - states[:, :, None, obstacles, :2], axis=-1).min(-1) < radius
    W = model.config.window
    by_hand = sum(inside[e, s + W:s + W + 5].sum() for e in range(len(test)) for s in range(states.shape[1] - W - 4))
    assert b["inside_obstacles"]["truth"] == by_hand >= len(test) * (states.shape[1] - W - 4) * 5
    assert 0 < b["inside_obstacles"]["predicted"] <= b["windows"] * 5 * len(agents)
    assert "predicted agent-steps inside an obstacle" in evaluation.format_breakdown(b)


def test_error_breakdown_by_the_truths_hardest_turn(trained, boids):
    model = trained[0]
    test = np.array(model.info["split"]["test"])
    b = evaluation.error_breakdown(model, boids, test, 5)
    quarters = b["by_turn"]
    assert len(quarters) == 4 and sum(q["windows"] for q in quarters) == b["windows"]
    assert sum(q["windows"] * q["swarmnet"] for q in quarters) / b["windows"] == pytest.approx(b["swarmnet"])
    assert sum(q["share"] for q in quarters) == pytest.approx(1.0)
    assert sum(q["windows"] * q["at_step_1"] for q in quarters) / b["windows"] == pytest.approx(b["at_step"][1])
    assert all(a["hardest_turn"][1] <= z["hardest_turn"][0] for a, z in zip(quarters, quarters[1:]))
    # The hardest turns again, another way: every agent's |dv| / dt per step, then the largest of
    # the 5 changes from each window's last input state.
    states = boids["states"][test].astype(np.float64)                  # (E', T, N, 4)
    agents = np.flatnonzero(boids["node_kind"] == ep.AGENT)
    per_step = np.linalg.norm(np.diff(states[:, :, agents, 2:], axis=1), axis=-1).max(-1) / float(boids["dt"])
    W = max(model.config.window, evaluation.REFERENCE_WINDOW)
    hardest = np.sort([per_step[e, s + W - 1:s + W + 4].max() for e in range(len(test))
                       for s in range(states.shape[1] - W - 4)])
    assert len(hardest) == b["windows"]
    assert quarters[0]["hardest_turn"][0] == pytest.approx(hardest[0], rel=1e-5)
    assert quarters[-1]["hardest_turn"][1] == pytest.approx(hardest[-1], rel=1e-5)
    half = sum(len(part) for part in np.array_split(np.arange(b["windows"]), 4)[:2])
    assert quarters[1]["hardest_turn"][1] == pytest.approx(hardest[half - 1], rel=1e-5)
    assert "the truth's hardest turn" in evaluation.format_breakdown(b)


def test_error_breakdown_by_the_agents_speed(trained, boids):
    model = trained[0]
    test = np.array(model.info["split"]["test"])
    b = evaluation.error_breakdown(model, boids, test, 5)
    quarters, agents = b["by_speed"], np.flatnonzero(boids["node_kind"] == ep.AGENT)
    assert len(quarters) == 4 and sum(q["agent_steps"] for q in quarters) == b["windows"] * len(agents)
    assert sum(q["agent_steps"] * q["at_step_1"] for q in quarters) / b["windows"] / len(agents) == pytest.approx(b["at_step"][1])
    assert sum(q["share"] for q in quarters) == pytest.approx(1.0)
    assert all(a["speed"][1] <= z["speed"][0] for a, z in zip(quarters, quarters[1:]))
    # By hand: each window's last input state and the truth's first step, every agent, then sorted by speed.
    states = boids["states"][test].astype(np.float64)                  # (E', T, N, 4)
    W = max(model.config.window, evaluation.REFERENCE_WINDOW)
    pairs = np.concatenate([states[:, s + W - 1:s + W + 1, agents, 2:] for s in range(states.shape[1] - W - 4)])   # (K, 2, A, 2)
    speed = np.linalg.norm(pairs[:, 0], axis=-1).ravel()
    change = np.linalg.norm(pairs[:, 1] - pairs[:, 0], axis=-1).ravel()[np.argsort(speed, kind="stable")]
    assert quarters[0]["speed"][0] == pytest.approx(speed.min(), rel=1e-5)
    assert quarters[-1]["speed"][1] == pytest.approx(speed.max(), rel=1e-5)
    assert [q["true_change"] for q in quarters] == pytest.approx([part.mean() for part in np.array_split(change, 4)], rel=1e-4)
    assert all(q["predicted_change"] > 0 for q in quarters)
    assert "agents at speed" in evaluation.format_breakdown(b)


def test_error_breakdown_without_obstacles_has_no_obstacle_split(trained):
    data = ep.validate(sims.simulate("boids", 6, agents=3, obstacles=0, steps=20, seed=4))
    b = evaluation.error_breakdown(trained[0], data, np.arange(6), 3)
    assert b["by_obstacle_approach"] == [] and b["windows"] == 6 * (20 - 7 - 3 + 1)


# ---- command line ----

@pytest.fixture(scope="module")
def files(tmp_path_factory, trained, boids):
    folder = tmp_path_factory.mktemp("cli")
    ep.save(str(folder / "boids.npz"), boids)
    other = sims.simulate("boids", 6, agents=4, obstacles=2, steps=20, seed=9)
    ep.save(str(folder / "other.npz"), other)
    return folder


def test_cli_train_eval_predict(files, capsys):
    model = files / "cli_model.npz"
    assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", str(model),
                    "--epoch-scale", "0.1", "--max-minutes", "0.05", "--seed", "2"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (files / "cli_model_history.png").read_bytes()[:4] == b"\x89PNG"      # the learning curve
    assert cli.main(["eval", "--model", str(model), "--data", str(files / "boids.npz"),
                    "--steps", "1", "5", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert set(table["horizons"]) == {"1", "5"} and table["episodes"] == 4      # the test split only
    assert table["horizons"]["5"]["ours"]["swarmnet"] > 0 and table["horizons"]["5"]["authors"]["swarmnet"] > 0
    assert cli.main(["eval", "--model", str(model), "--data", str(files / "other.npz"), "--steps", "5"]) == 0
    text = capsys.readouterr().out
    assert "6 held-out episodes" in text and "SwarmNet" in text       # another file: all its episodes
    assert cli.main(["eval", "--model", str(model), "--data", str(files / "other.npz"), "--steps", "5",
                    "--breakdown"]) == 0
    text = capsys.readouterr().out
    assert "where the 5-step error" in text and text.count("closest approach") == 4
    picture = files / "rollout.png"
    assert cli.main(["predict", "--model", str(model), "--data", str(files / "other.npz"),
                    "--episode", "2", "--out", str(picture)]) == 0
    assert picture.read_bytes()[:4] == b"\x89PNG"


def test_cli_sets_sizes_and_curriculum(files):
    model = files / "sized.npz"
    assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", str(model), "--conv", "4", "4", "4",
                    "--edge", "8", "8", "--node", "8", "--horizons", "1", "2", "--epochs", "1", "1",
                    "--batch", "32", "--lr", "2e-3", "1e-3", "--weight-decay", "0"]) == 0
    config = sn.load_checkpoint(str(model)).config
    assert (config.conv, config.edge, config.node) == ((4, 4, 4), (8, 8), (8,))
    assert (config.horizons, config.epochs, config.batch, config.lr) == ((1, 2), (1, 1), (32, 32), (2e-3, 1e-3))
    assert config.weight_decay == 0


@pytest.mark.parametrize("argv, message", [
    (["train", "--data", "missing.npz", "--out", "{d}/m.npz"], "no such file"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.txt"], "ending in .npz"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/nowhere/m.npz"], "does not exist"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--epoch-scale", "0"], "--epoch-scale 0.0: expected a finite number > 0"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--dropout", "1.5"], "probability"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--epochs", "1", "2"], "one per stage"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--lr", "0"], "--lr 0.0: expected numbers > 0"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--lr", "1e-3", "0"], "expected one number or 4"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--edge", "0"], "widths >= 1"),
    (["train", "--data", "{d}/boids.npz", "--out", "{d}/m.npz", "--weight-decay", "-1"], ">= 0"),
    (["eval", "--model", "{d}/boids.npz", "--data", "{d}/boids.npz"], "not a SwarmNet checkpoint"),
    (["predict", "--model", "{model}", "--data", "{d}/boids.npz", "--episode", "99", "--out", "{d}/x.png"],
     "expected 0 to 39"),
])
def test_cli_errors_exit_2_with_a_message(files, trained, capsys, argv, message):
    assert cli.main([a.format(d=files, model=trained[1]) for a in argv]) == 2
    assert message in capsys.readouterr().err
    assert not (files / "m.npz").exists()


def test_cli_without_a_command_explains_itself(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main([])
    assert stop.value.code == 2 and "--demo" in capsys.readouterr().err


def test_bench_reports_each_case_against_its_own_products_with_the_threads_asked_for(monkeypatch):
    import threadpoolctl
    threads, rate = [], bench.training_step_rate

    def counting(*args, **kwargs):
        threads.append({info["num_threads"] for info in threadpoolctl.threadpool_info() if info["user_api"] == "blas"})
        return rate(*args, **kwargs)

    monkeypatch.setattr(bench, "training_step_rate", counting)
    for asked in (1, 2):                                           # whatever the environment's own setting
        lines, threads[:] = [], []
        bench.bench(batch=8, seconds=0.01, threads=asked, log=lines.append)
        rows = [line.split() for line in lines[2:]]
        assert [(row[0], row[1], row[2]) for row in rows] == [("default", "5", "8"), ("paper", "5", "8"),
                                                               ("geometry", "5", "8"), ("default", "20", "64")]
        assert all(float(row[-1].rstrip("%")) > 0 and float(row[6]) > 0 for row in rows)
        assert threads == [{asked}] * 4 and f"BLAS threads: {asked}" in lines[0]


def test_the_step_products_are_the_forward_flops_and_twice_them_backward():
    kind = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 5)
    graph = sn.Graph.build(kind, ep.edge_types(kind))
    for config in [*sn.CONFIGS.values(), dataclasses.replace(sn.CONFIGS["default"], geometry=True)]:
        forward, backward = bench.step_products(config, graph, batch=3)
        flops = lambda shapes: sum(2 * m * k * n for m, k, n in shapes)
        assert flops(forward) == 3 * bench.forward_flops(config, graph)
        assert flops(backward) == 2 * flops(forward)
        # Every weight is in one forward product: its (inner, columns), or the Conv1D's flattened kernel.
        weights = sum(np.prod(shape) for name, (shape, _) in config.layout().items() if name.endswith(".W"))
        assert sum(k * n for _, k, n in forward) == weights


FAULTS_OF_TEMPORARIES = """
import sys
import bench
if sys.argv[1] == "reuse" and not bench.reuse_freed_memory():
    print("unsupported")
    sys.exit()
print(bench.faults_of_temporaries())
"""


def test_reusing_freed_memory_stops_the_page_faults_of_repeated_temporaries():
    """A fresh process each, since the setting is process-wide: without it every repeat faults in
    its 24 MiB again (about 6,000 faults), with it the memory of the first is reused."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    faults = {how: subprocess.run([sys.executable, "-c", FAULTS_OF_TEMPORARIES, how], cwd=root, check=True,
                                  capture_output=True, text=True).stdout.strip() for how in ("default", "reuse")}
    if faults["reuse"] == "unsupported":
        pytest.skip("not glibc: reuse_freed_memory() does nothing here")
    assert float(faults["default"]) > 1000
    assert float(faults["reuse"]) < 100


def test_flop_count_of_the_paper_configuration():
    """design.md: about 575k weights and 4-5 MFLOP per node window per training step."""
    kind = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 5)
    graph = sn.Graph.build(kind, ep.edge_types(kind))
    weights = sum(p.size for p in sn.init_params(sn.CONFIGS["paper"], np.random.default_rng(0)).values())
    per_node = 3 * bench.forward_flops(sn.CONFIGS["paper"], graph) / len(kind)
    assert 540_000 < weights < 600_000
    assert 3e6 < per_node < 6e6


def test_the_demo_is_a_fixed_amount_of_work_whatever_the_clock_says(tmp_path, monkeypatch):
    lines = []
    table = cli.demo(seed=1, folder=str(tmp_path / "idle"), episodes=40, log=lines.append)
    assert set(table["horizons"]) == {5, 40}
    assert (tmp_path / "idle" / "demo.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "idle" / "model.npz").exists() and (tmp_path / "idle" / "boids.npz").exists()
    assert json.loads((tmp_path / "idle" / "demo.json").read_text())["horizons"]["40"] == \
        json.loads(json.dumps(table))["horizons"]["40"]
    assert any("baselines" in line for line in lines)
    # A machine so busy that every reading of the clock is an hour later: the same computation,
    # so the same table, bit for bit. Only --max-minutes lets the clock stop the training.
    hours = iter(range(0, 10**9, 3600))
    monkeypatch.setattr(sn.time, "perf_counter", lambda: float(next(hours)))
    busy = cli.demo(seed=1, folder=str(tmp_path / "busy"), episodes=40, log=lambda text: None)
    assert busy == table
    cut = cli.demo(seed=1, folder=str(tmp_path / "cut"), episodes=40, max_minutes=1, log=lambda text: None)
    assert cut["horizons"][40]["ours"]["swarmnet"] != table["horizons"][40]["ours"]["swarmnet"]


# The demo's table under other BLAS kernels (OPENBLAS_CORETYPE Sandybridge and Prescott) differed
# from results/demo.json's by up to 0.5%: training passes the rounding on.
DEMO_TOLERANCE = 0.02


@pytest.mark.slow
def test_the_demo_gives_its_committed_table_and_beats_both_baselines(tmp_path):
    """The README's promise: python swarmnet.py --demo prints results/demo.json's table."""
    table = json.loads(json.dumps(cli.demo(seed=0, folder=str(tmp_path), log=lambda text: None)))
    with open(os.path.join(ROOT, "results", "demo.json")) as f:
        committed = json.load(f)
    for horizon, row in table["horizons"].items():
        for convention in ("ours", "authors"):
            assert row[convention]["swarmnet"] < min(row[convention]["copy_last"], row[convention]["constant_velocity"])
            assert row[convention]["swarmnet"] == pytest.approx(committed["horizons"][horizon][convention]["swarmnet"],
                                                                rel=DEMO_TOLERANCE)
    assert table["picture"]["episode"] == committed["picture"]["episode"]


def test_the_committed_demo_beats_both_baselines_and_its_picture_reaches_the_goal():
    with open(os.path.join(ROOT, "results", "demo.json")) as f:
        demo = json.load(f)
    for row in demo["horizons"].values():
        for convention in ("ours", "authors"):
            assert row[convention]["swarmnet"] < min(row[convention]["copy_last"], row[convention]["constant_velocity"])
    predicted, true = demo["picture"]["goal"]
    assert predicted < 2 * true                                    # the predicted agents get to the goal too


def test_the_readmes_demo_timings_and_kernel_spread_are_the_measured_ones():
    with open(os.path.join(ROOT, "results", "demo.json")) as f:
        demo = json.load(f)
    with open(os.path.join(ROOT, "results", "demo_runs.json")) as f:
        runs = json.load(f)
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        readme = " ".join(f.read().split())
    idle = runs["idle_wall_seconds"]
    assert f"idle {min(idle):.0f}-{max(idle):.0f} s" in readme
    assert f"beside two busy loops {sn.clock(runs['busy_wall_seconds'])}" in readme and runs["busy_table_identical_to_idle"]
    spread = max(abs(other[h][c] - demo["horizons"][h][c]["swarmnet"]) / demo["horizons"][h][c]["swarmnet"]
                 for other in runs["swarmnet_under_other_kernels"].values() for h in ("5", "40") for c in ("ours", "authors"))
    assert f"its figures moved by up to {spread:.1%}" in readme and spread < DEMO_TOLERANCE


def test_the_readmes_demo_output_is_the_committed_run():
    with open(os.path.join(ROOT, "results", "demo.json")) as f:
        demo = json.load(f)
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        readme = f.read()
    block = readme[readme.index("It\nends like this"):readme.index("![the demo's picture")]
    rows = {line[:30].strip(): line[30:].split() for line in block.splitlines() if line.startswith(
        ("SwarmNet   ", "copy last state", "constant velocity"))}
    names = {"SwarmNet": "swarmnet", "copy last state": "copy_last", "constant velocity": "constant_velocity"}
    assert set(rows) == set(names)
    for label, method in names.items():
        expected = [demo["horizons"][h][c][method] for c in ("ours", "authors") for h in ("5", "40")]
        assert [float(x) for x in rows[label]] == pytest.approx(expected, abs=1e-4, rel=1e-4), label
    picture = demo["picture"]
    assert f"test episode {picture['episode']}," in block and f"are {picture['goal'][0]:.1f} from the goal" in block
    assert f"{picture['inside'][0]:.0%} of the predicted agent-steps are inside" in block


def test_micro_batches_give_the_gradients_of_the_whole_batch(boids):
    """Working through a batch in parts is an implementation detail: the numbers must not change."""
    config = dataclasses.replace(QUICK, weight_decay=0.0)
    model = sn.Model(sn.init_params(config, np.random.default_rng(0), np.float64), config,
                     sn.measure_scales(boids, np.arange(30)))
    states = boids["states"].astype(np.float64)
    graph = sn.graph_groups(boids)[0][0]
    index = sn.window_index(np.arange(5), 20, config.window, 3)[:23]
    whole_loss, whole = sn.batch_gradients(model, states, graph, index, 3, micro_batch=1000)
    parts_loss, parts = sn.batch_gradients(model, states, graph, index, 3, micro_batch=4)
    assert parts_loss == pytest.approx(whole_loss, rel=1e-12)
    for name in whole:
        np.testing.assert_allclose(parts[name], whole[name], rtol=1e-9, atol=1e-14)


# ---- the two metrics, by hand ----

def test_both_conventions_on_a_case_worked_by_hand():
    """One agent and a goal, 12 steps: the agent rests until step 8, then moves 1 along x per step.

    Copying the last state (and a model whose read-out is zero, which predicts the same) over the
    4 windows of a 2-step evaluation (starts 0..3) misses by 0, 1, 1 + 4 and 1 + 4: 11 in all.
    Ours: MSE 11 / (4 windows * 2 steps * 1 agent * 4) = 11/32 over b = 3 changes of 1 in
    11 * 4 agent values = 3/44, so 484/96. The authors': MSE over both nodes 11/64, over b = the
    one change of 1 inside the four input windows (6 changes * 2 nodes * 4 each), 1/192: so 33.
    """
    W, P, T = 7, 2, 12
    states = np.zeros((1, T, 2, 4), np.float32)
    states[0, 9:, 1, 0] = [1, 2, 3]
    kind = np.array([ep.GOAL, ep.AGENT])
    data = {"states": states, "node_kind": kind, "edge_type": ep.edge_types(kind), "dt": 1.0, "meta": {}}
    config = sn.Config(conv=(4, 4, 4), edge=(4, 4), node=(4,))
    params = sn.init_params(config, np.random.default_rng(0))
    params["out.W"][:] = 0                                         # predicts the last state
    unit = np.ones(4, np.float32)
    model = sn.Model(params, config, sn.Scales(0 * unit, unit, unit, 1.0))
    row = evaluation.evaluate(model, data, np.arange(1), (P,))["horizons"][P]
    assert row["windows"] == 4
    assert row["ours"]["skip"] == pytest.approx(3 / 44)
    assert row["authors"]["skip"] == pytest.approx(1 / 192)
    for name in ("swarmnet", "copy_last", "constant_velocity"):   # velocities are 0: constant = copy
        assert row["ours"][name] == pytest.approx(484 / 96)
        assert row["authors"][name] == pytest.approx(33.0)


def test_the_table_shows_both_conventions_and_the_paper_only_beside_the_authors(trained, boids):
    model = trained[0]
    table = evaluation.evaluate(model, boids, np.array(model.info["split"]["test"]), (1, 5))
    text = evaluation.format_table(table, {5: 0.2338})
    header, paper_row = text.splitlines()[1], next(l for l in text.splitlines() if l.startswith("paper"))
    assert "ours" in header and "authors'" in header
    assert paper_row.index("0.2338") > header.index("authors'")   # in the authors' columns
    assert "paper's convention" in text


def test_the_paper_is_quoted_only_for_data_of_the_authors_variant():
    authors = ep.validate(sims.simulate("boids", 3, seed=0, variant="authors"))
    assert evaluation.paper_reference(authors) == evaluation.PAPER["boids"]
    assert evaluation.paper_reference(ep.validate(sims.simulate("boids", 3, seed=0))) is None
    assert evaluation.paper_reference(ep.validate(sims.simulate("boids", 3, agents=6, seed=0, variant="authors"))) is None
    assert evaluation.paper_reference(ep.validate(sims.simulate("chaser", 3, seed=0, variant="authors"))) == evaluation.PAPER["chaser"]


def test_combining_tables_gives_means_and_the_sample_deviation():
    def table(value):
        row = {"swarmnet": value, "copy_last": 9.0, "constant_velocity": 2.0, "skip": 1.5}
        return {"episodes": 10, "horizons": {5: {"windows": 3, "ours": dict(row), "authors": dict(row)}}}
    combined = evaluation.combine_tables([table(1.0), table(2.0), table(6.0)])
    ours = combined["horizons"][5]["ours"]
    assert combined["models"] == 3 and ours["swarmnet"] == pytest.approx(3.0)
    assert ours["swarmnet_std"] == pytest.approx(np.sqrt(((1 - 3) ** 2 + (2 - 3) ** 2 + (6 - 3) ** 2) / 2))
    assert ours["copy_last"] == 9.0
    assert "±" in evaluation.format_table(combined)
    with pytest.raises(ValueError, match="same episodes"):
        evaluation.combine_tables([table(1.0), {**table(1.0), "episodes": 11}])


# ---- seeds ----

def test_the_split_is_fixed_by_default_and_training_seeds_change_only_the_weights(boids):
    short = dataclasses.replace(QUICK, epochs=(1, 1))
    a, b = quiet(boids, short, seed=0), quiet(boids, short, seed=1)
    c = quiet(boids, short, seed=0, split_seed=1)
    assert a.info["split"] == b.info["split"] != c.info["split"]
    assert (a.info["seed"], a.info["split_seed"], c.info["split_seed"]) == (0, 0, 1)
    assert not np.array_equal(a.params["node.0.W"], b.params["node.0.W"])


# ---- training that survives a stop ----

RESUMABLE = dataclasses.replace(QUICK, dropout=0.1)    # dropout: the random state must come back too


def final_state(path):
    model, state = sn.load_training_state(str(path))
    return model, state


def assert_same_run(a, b):
    """Two checkpoints of the same training: the same best and current weights, Adam, history."""
    (model_a, state_a), (model_b, state_b) = final_state(a), final_state(b)
    for name in model_a.params:
        np.testing.assert_array_equal(model_a.params[name], model_b.params[name])
        np.testing.assert_array_equal(state_a.params[name], state_b.params[name])
    assert sorted(state_a.adam) == sorted(state_b.adam) and state_a.adam["t"] == state_b.adam["t"]
    for name in state_a.adam:
        np.testing.assert_array_equal(state_a.adam[name], state_b.adam[name])
    assert state_a.rng.bit_generator.state == state_b.rng.bit_generator.state
    assert [(r["stage"], r["epoch"], r["train"], r["val"]) for r in model_a.info["history"]] == \
           [(r["stage"], r["epoch"], r["train"], r["val"]) for r in model_b.info["history"]]
    assert state_a.finished and state_b.finished


@pytest.fixture(scope="module")
def uninterrupted(boids, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "whole.npz"
    model = quiet(boids, RESUMABLE, seed=4, out=str(out))
    return model, out


def test_a_run_killed_after_an_epoch_resumes_to_the_same_weights(boids, uninterrupted, tmp_path):
    out = tmp_path / "killed.npz"

    def killed_after_the_second_epoch(line):
        if "epoch 2/2" in line:                                    # its checkpoint is written by now
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        sn.train(boids, RESUMABLE, seed=4, out=str(out), log=killed_after_the_second_epoch)
    _, state = final_state(out)
    assert (state.stage, state.epoch, state.batch, state.finished) == (2, 1, 0, False)
    lines = []
    model = sn.resume(str(out), boids, log=lines.append)
    assert "resuming" in lines[0] and "stage 2, epoch 1" in lines[0]
    assert_same_run(uninterrupted[1], out)
    for name in model.params:
        np.testing.assert_array_equal(model.params[name], uninterrupted[0].params[name])


def test_a_run_stopped_by_its_budget_after_every_batch_resumes_to_the_same_weights(boids, uninterrupted, tmp_path):
    out = tmp_path / "budget.npz"
    sn.train(boids, RESUMABLE, seed=4, out=str(out), max_minutes=1e-9, log=lambda text: None)
    stops = 1
    while not final_state(out)[1].finished:
        _, state = final_state(out)
        assert final_state(out)[0].info["stopped_early"]
        sn.resume(str(out), boids, max_minutes=1e-9, log=lambda text: None)   # one batch each time
        stops += 1
    assert stops > 10                                              # many stops, most of them mid-epoch
    assert_same_run(uninterrupted[1], out)


def test_resume_refuses_what_it_cannot_continue(boids, uninterrupted, tmp_path):
    with pytest.raises(ValueError, match="nothing to resume"):
        sn.resume(str(uninterrupted[1]), boids)                    # finished
    other = ep.validate(sims.simulate("boids", 40, agents=3, steps=20, seed=4))
    with pytest.raises(ValueError, match="another data set"):
        sn.resume(str(uninterrupted[1]), other)
    old = tmp_path / "old.npz"
    sn.save_checkpoint(str(old), uninterrupted[0])                 # a model without a training state
    with pytest.raises(sn.CheckpointError, match="no training state"):
        sn.resume(str(old), boids)


TINY = ["--conv", "4", "4", "4", "--edge", "8", "8", "--node", "8", "--epoch-scale", "0.1"]   # seconds, not minutes


def test_cli_resume_continues_and_refuses_new_settings(files, capsys):
    model = files / "resumed.npz"
    argv = ["train", "--data", str(files / "boids.npz"), "--out", str(model)]
    assert cli.main(argv + [*TINY, "--max-minutes", "1e-9"]) == 0
    assert "--resume" in capsys.readouterr().out
    assert cli.main(argv + ["--resume", "--seed", "3"]) == 2
    assert "drop --seed" in capsys.readouterr().err
    assert cli.main(argv + ["--resume"]) == 0
    assert "resuming" in capsys.readouterr().out and final_state(model)[1].finished
    assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", str(files / "none.npz"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_cli_eval_of_several_seeds_reports_mean_and_deviation(files, capsys):
    paths = []
    for seed in ("0", "1"):
        paths.append(str(files / f"seed{seed}.npz"))
        assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", paths[-1], *TINY, "--seed", seed]) == 0
    capsys.readouterr()
    assert cli.main(["eval", "--model", *paths, "--data", str(files / "boids.npz"), "--steps", "5"]) == 0
    text = capsys.readouterr().out
    assert "over 2 models" in text and "±" in text and "--variant authors" in text
    assert cli.main(["eval", "--model", *paths, "--data", str(files / "boids.npz"), "--steps", "5", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["models"] == 2 and sorted(table["per_model"]) == sorted(paths) and table["paper"] is None
    mean = np.mean([t["horizons"]["5"]["ours"]["swarmnet"] for t in table["per_model"].values()])
    assert table["horizons"]["5"]["ours"]["swarmnet"] == pytest.approx(mean)
    other_split = str(files / "split1.npz")
    assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", other_split, *TINY, "--split-seed", "1"]) == 0
    assert cli.main(["eval", "--model", paths[0], other_split, "--data", str(files / "boids.npz")]) == 2
    assert "different test episodes" in capsys.readouterr().err



def test_cli_eval_of_the_validation_split_measures_the_validation_episodes_alone(files, capsys):
    path, data = str(files / "seed0.npz"), str(files / "boids.npz")
    if not os.path.exists(path):
        assert cli.main(["train", "--data", data, "--out", path, *TINY]) == 0
    model, episodes = sn.load_checkpoint(path), ep.load(data)
    capsys.readouterr()
    tables = {}
    for split in ("test", "val"):
        assert cli.main(["eval", "--model", path, "--data", data, "--steps", "5", "--split", split, "--json"]) == 0
        tables[split] = json.loads(capsys.readouterr().out)["horizons"]["5"]
        chosen = np.array(model.info["split"][split])
        direct = evaluation.evaluate(model, episodes, chosen, (5,))["horizons"][5]
        assert tables[split]["authors"]["swarmnet"] == pytest.approx(direct["authors"]["swarmnet"], rel=1e-6)
    assert tables["val"]["authors"]["swarmnet"] != pytest.approx(tables["test"]["authors"]["swarmnet"], rel=1e-3)
    assert cli.main(["eval", "--model", path, "--data", data, "--steps", "5", "--split", "val"]) == 0
    assert "held-out validation episodes" in capsys.readouterr().out
    assert cli.main(["eval", "--model", path, "--sizes", "3", "--split", "val"]) == 2
    assert "give no --data, --breakdown or --split" in capsys.readouterr().err

# ---- training options: input noise, gradient clipping, the kinematic read-out ----

def test_clipping_scales_all_gradients_together_to_the_norm(rng=np.random.default_rng(0)):
    grads = {"a": rng.standard_normal((3, 4)), "b": rng.standard_normal(5)}
    before = {k: v.copy() for k, v in grads.items()}
    norm = sn.clip_gradients(grads, 0.5)
    assert norm == pytest.approx(np.sqrt(sum((v ** 2).sum() for v in before.values())))
    assert np.sqrt(sum((v ** 2).sum() for v in grads.values())) == pytest.approx(0.5)
    for k in grads:                                                # the same direction
        np.testing.assert_allclose(grads[k], before[k] * 0.5 / norm)
    small = {k: v * 0.01 for k, v in before.items()}
    kept = {k: v.copy() for k, v in small.items()}
    sn.clip_gradients(small, 0.5)
    for k in small:
        np.testing.assert_array_equal(small[k], kept[k])


def test_input_noise_perturbs_what_the_model_sees_and_not_what_it_must_predict(trained, boids):
    model = trained[0]
    noisy = sn.Model(model.params, dataclasses.replace(model.config, input_noise=0.7), model.scales)
    graph = sn.Graph.build(boids["node_kind"], boids["edge_type"])
    states = boids["states"].astype(np.float32)
    index = np.array([[0, 0], [1, 3], [2, 5]])
    loss, _ = sn.batch_gradients(noisy, states, graph, index, 3, np.random.default_rng(4))
    window, future = sn.gather(states, index, model.config.window, 3)   # by hand, the same draws
    window = window + np.random.default_rng(4).standard_normal(window.shape).astype(np.float32) * (
        model.scales.delta * np.float32(0.7))
    predictions, _ = sn.rollout_forward(window, model.params, model.config, graph, model.scales, 3,
                                        future[:, :, graph.context])
    expected, _ = sn.mse_forward(predictions, future[:, :, graph.agents], model.scales.skip)
    assert loss == pytest.approx(expected, rel=1e-5)
    clean, _ = sn.batch_gradients(model, states, graph, index, 3, np.random.default_rng(4))
    assert clean != pytest.approx(loss, rel=1e-3)
    untouched = np.random.default_rng(4)                           # no noise: no draws
    sn.batch_gradients(model, states, graph, index, 3, untouched)
    assert untouched.random() == np.random.default_rng(4).random()
    with pytest.raises(ValueError, match="expected an rng"):     # noise without a generator: said, not a crash
        sn.batch_gradients(noisy, states, graph, index, 3)


def test_the_kinematic_readout_keeps_its_dt_and_refuses_another(boids, tmp_path):
    config = dataclasses.replace(QUICK, readout="kinematic", clip_norm=1.0, input_noise=0.3)
    out = tmp_path / "k.npz"
    model = quiet(boids, config, seed=0, out=str(out))
    loaded = sn.load_checkpoint(str(out))
    assert loaded.scales.dt == pytest.approx(float(boids["dt"])) and loaded.config == config
    slower = ep.validate(sims.simulate("boids", 4, agents=3, steps=20, dt=0.6, seed=1))
    with pytest.raises(ValueError, match="these episodes have dt 0.6"):
        evaluation.evaluate(model, slower, np.arange(4), (5,))
    with pytest.raises(ValueError, match="expected files of one dt"):
        quiet([boids, slower], config, seed=0)
    arrays = dict(np.load(out))
    for dt in (np.float64(0.0), None):
        broken = {k: v for k, v in {**arrays, "scales/dt": dt}.items() if v is not None}
        np.savez(tmp_path / "broken.npz", **broken)
        with pytest.raises(sn.CheckpointError, match="'scales/dt' (is array\\(0\\.\\); expected values > 0|is missing)"):
            sn.load_checkpoint(str(tmp_path / "broken.npz"))


def test_a_checkpoint_of_another_format_is_refused_saying_which_is_expected(trained, tmp_path):
    with np.load(trained[1]) as npz:
        arrays = dict(npz)
    np.savez(tmp_path / "old.npz", **{**arrays, "format": np.array("swarmnet-checkpoint-1")})
    with pytest.raises(sn.CheckpointError, match="format 'swarmnet-checkpoint-1'; expected swarmnet-checkpoint-2: "
                                                 "train the model again"):
        sn.load_checkpoint(str(tmp_path / "old.npz"))
    np.savez(tmp_path / "no_arch.npz", **{k: v for k, v in arrays.items() if k != "arch"})
    with pytest.raises(sn.CheckpointError, match="'arch' is missing"):
        sn.load_checkpoint(str(tmp_path / "no_arch.npz"))


def test_cli_sets_the_training_options_and_refuses_bad_ones(files, capsys):
    out = str(files / "options.npz")
    argv = ["train", "--data", str(files / "boids.npz"), "--out", out, *TINY]
    assert cli.main(argv + ["--readout", "kinematic", "--input-noise", "0.5", "--clip-norm", "2", "--centre",
                            "--geometry"]) == 0
    config = sn.load_checkpoint(out).config
    assert (config.readout, config.input_noise, config.clip_norm, config.centre, config.geometry) == (
        "kinematic", 0.5, 2.0, True, True)
    for flag, value in (("--input-noise", "-1"), ("--clip-norm", "nan")):
        assert cli.main(argv + [flag, value]) == 2
        assert f"{flag} {float(value)}: expected a number >= 0" in capsys.readouterr().err
    assert cli.main(argv[:5] + ["--resume", "--clip-norm", "1"]) == 2
    assert "drop --clip-norm" in capsys.readouterr().err


# ---- error against swarm size ----

def test_fresh_episodes_of_another_size_are_made_like_the_training_data(trained):
    model = trained[0]
    assert model.info["data_meta"]["simulator"] == "boids" and model.info["data_meta"]["agents"] == 3
    fresh = evaluation.episodes_like_training(model, agents=6, episodes=4, seed=11)
    direct = sims.simulate("boids", 4, agents=6, obstacles=1, steps=20, seed=11)
    np.testing.assert_array_equal(fresh["states"], direct["states"])
    without = sn.Model(model.params, model.config, model.scales, {**model.info, "data_meta": {}})
    with pytest.raises(ValueError, match="--sizes: the meta of the model's training data: 'simulator' is None"):
        evaluation.episodes_like_training(without, agents=6, episodes=4, seed=11)


def test_cli_eval_sizes_prints_a_row_per_size_and_draws_them(trained, tmp_path, capsys):
    plot = tmp_path / "sizes.png"
    argv = ["eval", "--model", str(trained[1]), "--sizes", "2", "6", "--size-episodes", "3", "--steps", "1", "5",
            "--plot", str(plot)]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit() and " / " in line]
    assert [row[0] for row in rows] == ["2", "6"] and "authors', 5 steps" in out
    assert plot.read_bytes()[:4] == b"\x89PNG"
    assert cli.main(argv + ["--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    expected = evaluation.evaluate(trained[0], evaluation.episodes_like_training(trained[0], 6, 3, 11), np.arange(3), (1, 5))
    assert table["sizes"]["6"]["horizons"]["5"]["authors"]["swarmnet"] == pytest.approx(
        expected["horizons"][5]["authors"]["swarmnet"])
    assert cli.main(argv[:3] + ["--sizes", "1"]) == 2
    assert "--sizes [1]: expected numbers of agents >= 2" in capsys.readouterr().err


def test_cli_eval_sizes_compares_models_on_the_same_fresh_episodes(trained, files, tmp_path, capsys):
    mean = str(tmp_path / "mean.npz")
    assert cli.main(["train", "--data", str(files / "boids.npz"), "--out", mean, *TINY, "--aggregation", "mean"]) == 0
    capsys.readouterr()
    argv = ["eval", "--model", str(trained[1]), mean, "--sizes", "2", "6", "--size-episodes", "3", "--steps", "5",
            "--plot", str(tmp_path / "both.png"), "--json"]
    assert cli.main(argv) == 0
    models = json.loads(capsys.readouterr().out)["models"]
    fresh = evaluation.episodes_like_training(trained[0], 6, 3, 11)
    for path, model in ((str(trained[1]), trained[0]), (mean, sn.load_checkpoint(mean))):
        assert models[path]["6"]["horizons"]["5"]["ours"]["swarmnet"] == pytest.approx(
            evaluation.evaluate(model, fresh, np.arange(3), (5,))["horizons"][5]["ours"]["swarmnet"])
    assert (tmp_path / "both.png").read_bytes()[:4] == b"\x89PNG"
    other = str(tmp_path / "other.npz")                             # trained on data made otherwise
    assert cli.main(["train", "--data", str(files / "other.npz"), "--out", other, *TINY]) == 0
    assert cli.main(argv[:2] + [str(trained[1]), other] + argv[4:-1]) == 2
    assert "model 2 was trained on data made otherwise than model 1's ('obstacles': 2 against 1)" in \
        capsys.readouterr().err


@pytest.fixture(scope="module")
def five_agents():
    return ep.validate(sims.simulate("boids", 200, agents=5, steps=30, seed=3))


@pytest.mark.parametrize("aggregation, generalises", [("mean", True), ("sum", False)])
def test_a_model_trained_on_five_agents_keeps_its_error_on_twelve(five_agents, aggregation, generalises):
    """The paper's sum fails other swarm sizes, in small: trained on 5 agents with it, a model's 5-step
    error on 12 agents was 18-30x its error on 5 (three seeds, 6.2-10.7 against 0.34-0.36); with
    the mean, 1.0-1.03x (0.33-0.35 against 0.32-0.34). The bound, 1.5x and below constant velocity,
    sits between the two, and the sum is the negative control that must break it."""
    config = dataclasses.replace(QUICK, epochs=(6, 3), aggregation=aggregation)
    model = quiet(five_agents, config, seed=0)
    errors = {}
    for agents in (5, 12):
        fresh = ep.validate(sims.simulate("boids", 20, agents=agents, steps=30, seed=11))
        errors[agents] = evaluation.evaluate(model, fresh, np.arange(20), (5,))["horizons"][5]["ours"]
    assert errors[5]["swarmnet"] < errors[5]["constant_velocity"] / 2      # it learned something on 5
    within = errors[12]["swarmnet"] < min(1.5 * errors[5]["swarmnet"], errors[12]["constant_velocity"])
    assert within == generalises, errors


def test_the_default_gathers_by_the_mean_and_the_papers_configuration_by_the_sum():
    assert sn.CONFIGS["default"].aggregation == "mean" and sn.CONFIGS["paper"].aggregation == "sum"
    assert sn.Config().aggregation == "sum"                        # and so do checkpoints that never said


def test_the_default_reads_out_kinematically_with_input_noise_and_the_paper_does_not():
    default, paper, bare = sn.CONFIGS["default"], sn.CONFIGS["paper"], sn.Config()
    assert (default.readout, default.input_noise) == ("kinematic", 0.3)
    assert (paper.readout, paper.input_noise) == (bare.readout, bare.input_noise) == ("change", 0.0)


# ---- several files: swarms of different sizes ----

@pytest.fixture(scope="module")
def two_sizes():
    return [ep.validate(sims.simulate("boids", 24, agents=agents, steps=20, seed=agents)) for agents in (3, 5)]


def test_training_on_two_swarm_sizes_splits_each_file_and_shares_the_scales(two_sizes, tmp_path, capsys):
    lines = []
    model = sn.train(two_sizes, QUICK, seed=0, out=str(tmp_path / "m.npz"), log=lines.append)
    assert "in 2 files (3 agents, 5 agents)" in lines[0]
    files = sn.training_files(model.info)
    assert len(files) == 2 and [f["data_meta"]["agents"] for f in files] == [3, 5]
    for known in files:                                            # each file split on its own
        assert sorted(sum(known["split"].values(), [])) == list(range(24))
    both = sn.measure_scales(two_sizes, [np.array(f["split"]["train"]) for f in files])
    one = sn.measure_scales(two_sizes[0], np.array(files[0]["split"]["train"]))
    assert model.scales.skip == pytest.approx(both.skip) and model.scales.skip != pytest.approx(one.skip)
    for i, data in enumerate(two_sizes):                           # eval picks each file's own test episodes
        assert sn.trained_on(model, data) == i
        np.testing.assert_array_equal(evaluation.held_out_episodes(model, data, lambda t: None), files[i]["split"]["test"])


def test_a_run_on_two_sizes_resumes_only_on_the_same_files_in_the_same_order(two_sizes, tmp_path):
    whole = sn.train(two_sizes, QUICK, seed=2, log=lambda text: None)
    out = tmp_path / "m.npz"
    sn.train(two_sizes, QUICK, seed=2, out=str(out), max_minutes=1e-9, log=lambda text: None)
    for wrong in (two_sizes[:1], two_sizes[::-1]):
        with pytest.raises(ValueError, match="same files, in the same order"):
            sn.resume(str(out), wrong)
    while not sn.load_training_state(str(out))[1].finished:
        sn.resume(str(out), two_sizes, max_minutes=1e-9, log=lambda text: None)
    resumed = sn.load_checkpoint(str(out))
    for name in whole.params:
        np.testing.assert_array_equal(resumed.params[name], whole.params[name])


def test_cli_trains_on_two_files(two_sizes, tmp_path, capsys):
    paths = [str(tmp_path / f"boids{i}.npz") for i in range(2)]
    for path, data in zip(paths, two_sizes):
        ep.save(path, data)
    assert cli.main(["train", "--data", *paths, "--out", str(tmp_path / "m.npz"), *TINY]) == 0
    assert "in 2 files" in capsys.readouterr().out
    assert cli.main(["eval", "--model", str(tmp_path / "m.npz"), "--data", paths[1], "--steps", "5"]) == 0
    assert "evaluating its 2 held-out test episodes" in capsys.readouterr().out   # 10% of 24


# ---- batches that mix edge layouts ----

def chaser_with_its_own_graphs(episodes=40):
    """Chaser episodes whose edges are each episode's true chase graph: one layout per episode."""
    data = ep.validate(sims.simulate("chaser", episodes, agents=4, steps=20, seed=1))
    edges = np.where(data["chase_graph"] == 1, ep.AGENT_EDGE, ep.NO_EDGE).astype(np.int8)   # [e, target, chaser]
    return ep.validate({**data, "edge_type": edges})


def test_windows_with_different_edges_share_full_batches():
    data = chaser_with_its_own_graphs()
    assert len(sn.graph_groups(data)) > 5                          # many layouts, one swarm shape
    split = {k: v for k, v in sn.split_episodes(40, 0).items()}
    part = sn.Part(data["states"].astype(np.float32), split, sn.shape_groups(data))
    batches = sn._batches([part], QUICK, 3, 64, np.random.default_rng(0))
    sizes = sorted(len(index) for _, _, index in batches)
    assert sizes[1:] == [64] * (len(sizes) - 1)                    # every batch full but one
    assert sum(sizes) == len(split["train"]) * (20 - 7 - 3 + 1)
    assert any(isinstance(graph, sn.BatchGraph) for _, graph, _ in batches)
    lines = []
    model = sn.train(data, QUICK, seed=0, log=lines.append)
    assert np.isfinite(model.info["history"][-1]["val"]) and not any("cannot share" in line for line in lines)


def test_the_progress_line_says_when_swarm_shapes_keep_batches_small():
    data = ep.validate(sims.simulate("boids", 40, agents=3, steps=20, seed=3))
    kinds = np.broadcast_to(data["node_kind"], (40, 5)).copy()
    kinds[::2, 1] = ep.AGENT                                     # half the episodes: the obstacle is an agent
    edges = np.stack([ep.edge_types(k) for k in kinds])
    mixed = ep.validate({**data, "node_kind": kinds, "edge_type": edges})
    lines = []
    sn.train(mixed, dataclasses.replace(QUICK, batch=(64, 64)), seed=0, log=lines.append)
    assert any("2 swarm shapes, which cannot share a batch" in line for line in lines)
    lines = []                                                     # one shape, fewer windows than a batch:
    sn.train(data, dataclasses.replace(QUICK, batch=(1024, 1024)), seed=0, log=lines.append)   # not the shapes' fault
    assert not any("cannot share a batch" in line for line in lines)


# ---- fine-tuning: the authors' transfer to other swarm sizes ----

def test_fine_tuning_trains_only_the_chosen_groups_and_keeps_the_scales(trained, tmp_path):
    model, _, _ = trained
    seven = ep.validate(sims.simulate("boids", 30, agents=7, steps=20, seed=4))
    config = dataclasses.replace(model.config, trainable=("node", "out"), horizons=(1,), epochs=(2,),
                                 batch=(64,), lr=(3e-3,))
    tuned = quiet(seven, config, seed=1, init=model)
    for name, before in model.params.items():
        changed = not np.array_equal(tuned.params[name], before)
        assert changed == (sn.weight_group(name) in ("node", "out")), name
    for field in ("mean", "std", "delta", "skip", "dt"):
        np.testing.assert_array_equal(getattr(tuned.scales, field), getattr(model.scales, field))
    assert tuned.info["fine_tuned_from"]["data"] == model.info["data"]
    assert tuned.info["data_meta"]["agents"] == 7                     # what eval --sizes makes data like
    # and it learned something: on the 7-agent validation windows it beats the model it started from
    test = sn.split_episodes(30, 0)["val"]
    before, after = (evaluation.evaluate(m, seven, test, (3,))["horizons"][3]["ours"]["swarmnet"] for m in (model, tuned))
    assert after < before


def test_weight_groups_name_layers_without_their_numbers():
    assert [sn.weight_group(n) for n in ("conv1.W", "edge3.0.W", "edge1.score", "node.1.b", "out.W")] == \
        ["conv", "edge", "edge", "node", "out"]
    with pytest.raises(ValueError, match="trainable = 'nodes': expected weight groups of this model: conv, edge, node, out"):
        sn.Config(trainable=("nodes",)).check()


def test_cli_fine_tunes_from_a_checkpoint_and_refuses_what_does_not_fit(trained, files, capsys):
    _, path, _ = trained
    out = files / "tuned.npz"
    argv = ["train", "--data", str(files / "other.npz"), "--out", str(out), "--init", str(path)]
    assert cli.main(argv + ["--trainable", "node", "out", "--horizons", "1", "--epochs", "1"]) == 0
    assert "fine-tuning" in capsys.readouterr().out
    tuned = sn.load_checkpoint(str(out))
    assert tuned.config.trainable == ("node", "out") and tuned.config.edge == QUICK.edge
    for extra, message in ((["--edge", "8"], "its weight 'edge1.0.W' is (16, 16), this configuration's (16, 8)"),
                           (["--trainable", "decoder"], "--trainable decoder: expected weight groups"),
                           (["--config", "paper"], "--init fine-tunes the checkpoint's own configuration")):
        assert cli.main(argv + extra) == 2
        assert message in capsys.readouterr().err, extra
    assert cli.main(["train", "--data", str(files / "other.npz"), "--out", str(out), "--resume", "--init", str(path)]) == 2
    assert "drop --init" in capsys.readouterr().err
