"""Episodes that carry their own graphs (`edge_type` of shape (E, N, N)): training, evaluation,
predict, sample, calibrate, the experiments and the decentralised robots, on batches larger than
the micro-batch, each checked against the same windows run one layout at a time.

The data are chaser episodes whose graph is the true chase graph, with extra agent edges in every
other episode, so that the agents' in-degrees differ between episodes.
"""
import dataclasses

import numpy as np
import pytest

import episodes as ep
import evaluation
import experiments as ex
import gradcheck
import robots
import sampling
import sims
import swarmnet as sn

TINY = sn.Config(conv=(4, 4), edge=(6, 6), node=(6,), horizons=(1, 3), epochs=(1, 1), batch=(40, 40),
                 lr=(1e-3, 1e-3), weight_decay=1e-3)
quiet = lambda text: None


def with_own_graphs(data, seed=0):
    """`data` (a chaser file) with each episode's chase graph as its edge_type, plus agent edges
    drawn at random in the odd episodes."""
    chase = np.asarray(data["chase_graph"]) > 0                    # (E, A, A): chase[e, target, chaser]
    extra = np.random.default_rng(seed).random(chase.shape) < 0.5
    extra[0::2] = False
    edges = (chase | extra) & ~np.eye(chase.shape[1], dtype=bool)
    return ep.validate({**data, "edge_type": (edges * ep.AGENT_EDGE).astype(np.int8)})


@pytest.fixture(scope="module")
def chaser():
    return with_own_graphs(sims.simulate("chaser", 30, agents=4, steps=24, seed=2))


def test_the_fixture_has_many_layouts_and_in_degrees_that_differ_between_episodes(chaser):
    degrees = (chaser["edge_type"] > 0).sum(axis=1)                # (E, A): each agent's incoming edges
    assert len(sn.graph_groups(chaser)) > 6
    assert len({tuple(d) for d in degrees}) > 4 and degrees.min() == 1 and degrees.max() >= 2


def one_layout_at_a_time(model, chaser, states, index, horizon):
    """batch_gradients of the windows of each layout alone, combined with the loss's own weights:
    each layout's share of the windows (so the penalty, in every part, counts once)."""
    layout_of = np.zeros(len(states), dtype=int)
    groups = sn.graph_groups(chaser)
    for g, (_, members) in enumerate(groups):
        layout_of[members] = g
    loss, grads = 0.0, {}
    for g, (graph, _) in enumerate(groups):
        rows = index[layout_of[index[:, 0]] == g]
        if len(rows):
            share = len(rows) / len(index)
            part_loss, part_grads = sn.batch_gradients(model, states, graph, rows, horizon, micro_batch=10_000)
            loss += share * part_loss
            for name, value in part_grads.items():
                grads[name] = grads.get(name, 0) + share * value
    return loss, grads


def mixed_batch_error(chaser, batch, micro_batch):
    """The largest relative error between the loss and gradient of one batch that mixes layouts
    (a BatchGraph, worked through in micro-batches) and the one-layout-at-a-time ones, float64."""
    model = sn.Model(sn.init_params(TINY, np.random.default_rng(0), np.float64), TINY,
                     sn.measure_scales(chaser, np.arange(12)))
    states = chaser["states"].astype(np.float64)
    shape = sn.shape_groups(chaser)[0]
    index = sn.window_index(np.arange(12), states.shape[1], TINY.window, 3)
    index = index[np.random.default_rng(1).permutation(len(index))[:batch]]
    graph = sn.BatchGraph.from_edge_types(shape.graphs[0].node_kind, shape.edges[shape.layout[index[:, 0]]],
                                          dtype=np.float64)
    loss, grads = sn.batch_gradients(model, states, graph, index, 3, micro_batch=micro_batch)
    expected_loss, expected = one_layout_at_a_time(model, chaser, states, index, 3)
    return max([abs(loss - expected_loss) / expected_loss]
               + [gradcheck.relative_error(grads[name], expected[name]) for name in expected])


@pytest.mark.parametrize("batch, micro_batch", [(7, 16), (37, 16), (48, 16), (37, 1)])
def test_a_batch_that_mixes_layouts_has_the_gradient_of_its_layouts_taken_one_at_a_time(chaser, batch, micro_batch):
    assert mixed_batch_error(chaser, batch, micro_batch) < 1e-10


def test_the_mixed_batch_check_catches_micro_batches_given_the_first_windows_edges(chaser, monkeypatch):
    part = sn.BatchGraph.part
    monkeypatch.setattr(sn.BatchGraph, "part", lambda self, start, stop: part(self, 0, min(stop, self.windows) - start))
    assert mixed_batch_error(chaser, 37, 16) > 1e-3


def test_training_evaluation_predict_and_sample_run_on_own_graphs_with_batches_past_the_micro_batch(chaser, tmp_path):
    config = dataclasses.replace(TINY, batch=(300, 300))          # past the 256-window micro-batch
    model = sn.train(chaser, config, seed=0, out=str(tmp_path / "m.npz"), log=quiet)
    assert np.isfinite(model.info["history"][-1]["train"])
    test = np.array(model.info["split"]["test"])
    table = evaluation.evaluate(model, chaser, test, (1, 5), batch=3)
    other = evaluation.evaluate(model, chaser, test, (1, 5), batch=512)   # the batch size changes only the rounding
    for horizon, row in table["horizons"].items():
        for convention in ("ours", "authors"):
            assert row[convention] == pytest.approx(other["horizons"][horizon][convention], rel=1e-5)
    # Evaluation's own figure at 5 steps, against every window rolled out on its own episode's Graph.
    states = chaser["states"].astype(np.float32)
    error = count = 0.0
    for e in test:
        graph = sn.Graph.build(chaser["node_kind"], chaser["edge_type"][e])
        index = sn.window_index(np.array([e]), states.shape[1], evaluation.REFERENCE_WINDOW, 5)
        window, future = sn.gather(states, index, evaluation.REFERENCE_WINDOW, 5)
        predictions, _ = sn.rollout_forward(window[:, -config.window:], model.params, config, graph, model.scales,
                                            5, keep=False)
        error += float(((predictions - future[:, :, graph.agents]).astype(np.float64) ** 2).sum())
        count += predictions.size
    assert table["horizons"][5]["ours"]["swarmnet"] == pytest.approx(error / count / table["horizons"][5]["ours"]["skip"],
                                                                    rel=1e-5)
    episode = int(test[0])
    predictions, graph = evaluation.predict_episode(model, chaser, episode)
    assert [len(graph.src[t]) for t in sn.EDGE_TYPES] == [0, 0, int((chaser["edge_type"][episode] > 0).sum())]
    futures, truth, _ = sampling.sample_episode(model, chaser, episode, 0, 5, 4, np.random.default_rng(0), dropout=False)
    np.testing.assert_allclose(futures[0], predictions[:5], rtol=1e-4, atol=1e-4)   # same rollout, batch of 4
    scores = sampling.calibration(model, chaser, test, windows=2, samples=8, steps=5, at=3, log=quiet)
    assert all(np.isfinite(s["crps"]).all() for s in scores.values())


def test_evaluation_and_validation_batch_the_windows_of_many_layouts_together(chaser, monkeypatch):
    """30 episodes, one layout nearly each: their windows share batches of the requested size,
    so evaluation rolls out once per batch, not once per layout."""
    model = sn.Model(sn.init_params(TINY, np.random.default_rng(0)), TINY, sn.measure_scales(chaser, np.arange(30)))
    rollout, sizes = sn.rollout_forward, []
    monkeypatch.setattr(sn, "rollout_forward", lambda window, *args, **kwargs: sizes.append(len(window))
                        or rollout(window, *args, **kwargs))
    table = evaluation.evaluate(model, chaser, np.arange(30), (5,), batch=128)
    windows = table["horizons"][5]["windows"]
    assert sizes == [128] * (windows // 128) + [windows % 128]
    sizes.clear()
    index = sn.window_index(np.arange(30), chaser["states"].shape[1], TINY.window, 3)
    sn.evaluate_windows(model, chaser["states"].astype(np.float32), index, 3, sn.shape_groups(chaser), batch=100)
    assert sizes == [100] * (len(index) // 100) + [len(index) % 100]


def test_the_experiments_train_and_evaluate_a_file_with_own_graphs(chaser, tmp_path):
    data = str(tmp_path / "chaser.npz")
    ep.save(data, chaser)
    scale = dataclasses.replace(ex.SCALES["tiny"], horizons=(1, 3), epochs=(1, 1))
    step = ex.train_step(str(tmp_path), "swarmnet", data, 30, 0, scale, changes=(("batch", (300,)),))   # > 256
    trained, ran = ex.run_step(step, log=quiet)
    assert ran
    table, _ = ex.run_step(ex.eval_step(trained, data, (1, 5)), log=quiet)
    assert np.isfinite(table["horizons"]["5"]["authors"]["swarmnet"])


def test_the_decentralised_clone_predicts_each_episode_as_it_would_alone():
    world, _ = robots.make_world("boids", 3, 4, seed=0)
    model = sn.Model(sn.init_params(TINY, np.random.default_rng(0)), TINY,
                     sn.Scales(np.zeros(4, np.float32), np.full(4, 50, np.float32), np.ones(4, np.float32), 1.0, 0.3))
    window = np.random.default_rng(1).uniform(-60, 60, (3, TINY.window, len(world.node_kind), 4))
    clone = robots.Clone(model, radius=30.0)
    together = clone(window, world)                                # one BatchGraph for the 3 episodes
    edges = robots.visible_edges(window[:, -1], world, 30.0)
    assert len({e.tobytes() for e in edges}) == 3                  # three different graphs
    for e in range(3):
        graph = sn.Graph.build(world.node_kind, edges[e])
        alone, _ = sn.rollout_forward(window[e:e + 1].astype(np.float32), model.params, TINY, graph, model.scales,
                                      1, keep=False)
        expected = (alone[0, 0, :, :2].astype(np.float64) - window[e, -1, graph.agents, :2]) / world.dt
        np.testing.assert_allclose(together[e], expected, rtol=1e-4, atol=1e-3)


# ---- the chaser's true chase graph as its edges (the paper's SwarmNet was given it) ----

def test_with_chase_graph_gives_each_chaser_one_edge_from_its_target_and_the_command_line_writes_it(tmp_path):
    data = sims.simulate("chaser", 6, agents=5, steps=12, seed=3, variant="authors")
    chased = sims.with_chase_graph(data)
    assert chased["edge_type"].shape == (6, 5, 5) and chased["meta"]["graph"] == "chase"
    target, chaser = np.nonzero(data["chase_graph"][2])
    assert set(zip(*np.nonzero(chased["edge_type"][2]))) == set(zip(target, chaser))
    assert ((chased["edge_type"] == ep.AGENT_EDGE).sum(axis=1) == 1).all()   # one target each (targets = 1)
    ep.validate(chased)
    out = str(tmp_path / "chase.npz")
    assert sims.main(["chaser", "--episodes", "6", "--steps", "12", "--seed", "3", "--variant", "authors",
                      "--graph", "chase", "--out", out]) == 0
    np.testing.assert_array_equal(ep.load(out)["edge_type"], chased["edge_type"])
    with pytest.raises(ValueError, match="expected a chaser file"):
        sims.with_chase_graph(sims.simulate("boids", 2, agents=3, steps=5))


def test_a_model_trained_on_chase_graphs_gets_them_in_fresh_episodes_and_in_the_closed_loop(tmp_path):
    data = ep.validate(sims.with_chase_graph(sims.simulate("chaser", 20, agents=4, steps=14, seed=4)))
    config = dataclasses.replace(TINY, batch=(64, 64))
    model = sn.train(data, config, seed=0, log=quiet)
    fresh = evaluation.episodes_like_training(model, 4, 3, seed=9)
    assert fresh["edge_type"].shape == (3, 4, 4) and ((fresh["edge_type"] > 0).sum(axis=1) == 1).all()
    world, starts = robots.world_like_training(model, None, 3, None, seed=5)
    window = np.repeat(starts[:, None], TINY.window, axis=1)       # (E, W, A, 4): a chaser has no context
    window[..., 2:] = np.random.default_rng(2).normal(0, 2, window[..., 2:].shape)
    together = robots.Clone(model)(window, world)
    for e in range(3):
        graph = sn.Graph.build(world.node_kind, np.where(world.chase[e] == 1, ep.AGENT_EDGE, ep.NO_EDGE))
        alone, _ = sn.rollout_forward(window[e:e + 1].astype(np.float32), model.params, config, graph, model.scales,
                                      1, keep=False)
        expected = (alone[0, 0, :, :2].astype(np.float64) - window[e, -1, graph.agents, :2]) / world.dt
        np.testing.assert_allclose(together[e], expected, rtol=1e-4, atol=1e-3)
    boids_world, _ = robots.make_world("boids", 2, 4, seed=0)
    with pytest.raises(ValueError, match="expected a chaser world"):
        robots.Clone(model)(np.zeros((2, TINY.window, len(boids_world.node_kind), 4)), boids_world)
