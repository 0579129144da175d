"""SwarmNet model tests: gradient checks of the graph step, the loss and the whole rollout (each with
a negative control), and the model's invariants (permutation equivariance, any swarm size).

Gradient checks run in float64 with central differences; a correct backward must score a relative
error below 1e-6, and a deliberately wrong one above 1e-3 on the same checker.
"""
import dataclasses

import numpy as np
import pytest

import episodes as ep
import evaluation
import gradcheck
import swarmnet as sn

GOOD, BAD = 1e-6, 1e-3
TINY = sn.Config(conv=(3, 4), edge=(5, 6), node=(5,), weight_decay=0.0)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def boids_layout(agents=3, obstacles=1):
    kind = np.array([ep.GOAL] + [ep.OBSTACLE] * obstacles + [ep.AGENT] * agents)
    return kind, sn.Graph.build(kind, ep.edge_types(kind), dtype=np.float64)


def random_params(config, rng):
    """Weights of order one (the real read-out starts near zero, which would hide a wrong gradient)."""
    return {k: rng.standard_normal(v.shape) * 0.5 for k, v in sn.init_params(config, rng, np.float64).items()}


def random_scales(rng):
    return sn.Scales(rng.standard_normal(4) * 0.1, rng.uniform(0.5, 2.0, 4), rng.uniform(0.5, 1.5, 4), 1.3,
                     dt=0.3)


def worst_error(loss, arrays, grads):
    """Largest relative error between analytic `grads` and central differences of loss() over arrays."""
    return max(gradcheck.relative_error(grads[name], gradcheck.numerical_gradient(loss, arrays[name])) for name in arrays)


# ---- the graph ----

def test_graph_sums_messages_into_their_destination_agents(rng):
    kind, graph = boids_layout(agents=3)
    for t in sn.EDGE_TYPES:
        messages = rng.standard_normal((2, len(graph.src[t]), 3))
        summed = graph.into_agents[t] @ messages                   # (2, A, 3)
        expected = np.zeros_like(summed)
        for e in range(len(graph.src[t])):                         # the slow, obvious way
            expected[:, graph.dst[t][e]] += messages[:, e]
        np.testing.assert_allclose(summed, expected)
        assert (kind[graph.src[t]] == {1: ep.GOAL, 2: ep.OBSTACLE, 3: ep.AGENT}[t]).all()
    assert len(graph.src[3]) == 3 * 2 and len(graph.src[1]) == 3 and len(graph.src[2]) == 3


# ---- the messages (edge MLP with the factorised first layer) ----

def messages_case(rng, geometry=False):
    kind, graph = boids_layout(agents=3)
    h = rng.standard_normal((2, len(kind), 4))
    extra = sn.GEOMETRY * geometry
    layers = [(rng.standard_normal((8 + extra, 5)), rng.standard_normal(5)),
              (rng.standard_normal((5, 6)), rng.standard_normal(6))]
    g = rng.standard_normal((2, len(graph.src[3]), sn.GEOMETRY)) if geometry else None
    return graph, h, layers, rng.standard_normal((2, len(graph.src[3]), 6)), g


def messages_error(backward, rng, geometry=False):
    graph, h, layers, G, g = messages_case(rng, geometry)
    arrays = {"h": h, "W0": layers[0][0], "b0": layers[0][1], "W1": layers[1][0], "b1": layers[1][1],
              **({"g": g} if geometry else {})}

    def loss():
        out, _ = sn.messages_forward(h, h[:, graph.agents], layers, graph, 3, geometry=g)
        return np.sum(out * G)

    _, cache = sn.messages_forward(h, h[:, graph.agents], layers, graph, 3, geometry=g)
    dh, dh_agents, grads, d_geometry = backward(G, cache)
    dh = dh.copy()
    dh[:, graph.agents] += dh_agents
    analytic = {"h": dh, "W0": grads[0][0], "b0": grads[0][1], "W1": grads[1][0], "b1": grads[1][1],
                **({"g": d_geometry} if geometry else {})}
    return worst_error(loss, arrays, analytic)


@pytest.mark.parametrize("geometry", [False, True], ids=["pairs", "with-geometry"])
def test_messages_gradients(rng, geometry):
    assert messages_error(sn.messages_backward, rng, geometry) < GOOD


def test_messages_checker_rejects_a_backward_that_forgets_the_destination(rng):
    def forgets_destination(d, cache):
        dh, dh_agents, grads, d_geometry = sn.messages_backward(d, cache)
        return dh, 0 * dh_agents, grads, d_geometry
    assert messages_error(forgets_destination, rng) > BAD


@pytest.mark.parametrize("geometry", [False, True], ids=["pairs", "with-geometry"])
def test_messages_match_the_unfactorised_mlp_on_concatenated_pairs(rng, geometry):
    graph, h, layers, _, g = messages_case(rng, geometry)
    out, _ = sn.messages_forward(h, h[:, graph.agents], layers, graph, 3, geometry=g)
    pairs = [h[:, graph.src[3]], h[:, graph.agents][:, graph.dst[3]]] + ([g] if geometry else [])
    expected, _ = sn.mlp_forward(np.concatenate(pairs, axis=-1), layers)   # (B, E, 2C [+ GEOMETRY])
    np.testing.assert_allclose(out, expected, rtol=1e-12)


# ---- the graph step ----

def step_error(rng, backward=sn.step_backward, config=TINY):
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(config, rng), random_scales(rng)
    window = rng.standard_normal((2, config.window, len(kind), 4))
    G = rng.standard_normal((2, 3, 4))

    def loss():
        out, _ = sn.step_forward(window, params, config, graph, scales)
        return np.sum(out * G)

    _, cache = sn.step_forward(window, params, config, graph, scales)
    d_window, grads = backward(G, cache)
    return worst_error(loss, {**params, "window": window}, {**grads, "window": d_window})


def test_graph_step_gradients(rng):
    assert step_error(rng) < GOOD


def test_graph_step_checker_rejects_a_backward_without_the_residual(rng):
    def no_residual(d, cache):
        d_window, grads = sn.step_backward(d, cache)
        d_window[:, -1, cache[6].agents] -= d                      # drop the "last state +" path
        return d_window, grads
    assert step_error(rng, no_residual) > BAD


def test_graph_step_gradients_with_mean_aggregation(rng):
    assert step_error(rng, config=dataclasses.replace(TINY, aggregation="mean")) < GOOD


def test_mean_aggregation_checker_rejects_a_backward_that_sums(rng):
    def summing_backward(d, cache):
        cache = list(cache)
        cache[8] = {t: (graph, t, "sum") for t, (graph, _, _) in cache[8].items()}   # forward took the mean
        return sn.step_backward(d, tuple(cache))
    assert step_error(rng, summing_backward, dataclasses.replace(TINY, aggregation="mean")) > BAD


KINEMATIC = dataclasses.replace(TINY, readout="kinematic")


def test_graph_step_gradients_with_the_kinematic_readout(rng):
    assert step_error(rng, config=KINEMATIC) < GOOD


def test_kinematic_checker_rejects_a_backward_that_forgets_velocity_moves_position(rng):
    def forgets(d, cache):
        cache = list(cache)
        cache[5] = dataclasses.replace(cache[5], readout="change")  # forward was kinematic
        return sn.step_backward(d, tuple(cache))
    assert step_error(rng, forgets, KINEMATIC) > BAD


def test_a_kinematic_readout_that_predicts_no_change_is_constant_velocity(rng):
    """With a zero read-out the velocity is kept and the position moves by dt x velocity: exactly
    the constant-velocity baseline, worked out independently by baseline_predictions."""
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(KINEMATIC, rng), random_scales(rng)
    params["out.W"][:], params["out.b"][:] = 0, 0
    window = rng.standard_normal((2, KINEMATIC.window, len(kind), 4))
    out, _ = sn.step_forward(window, params, KINEMATIC, graph, scales)
    _, constant = evaluation.baseline_predictions(window, 1, scales.dt)
    np.testing.assert_allclose(out, constant[:, 0, graph.agents], rtol=1e-12)
    changed, _ = sn.step_forward(window, params, TINY, graph, scales)   # the paper's read-out copies instead
    np.testing.assert_allclose(changed, window[:, -1, graph.agents], rtol=1e-12)


CENTRED = dataclasses.replace(KINEMATIC, centre=True)


def test_graph_step_gradients_with_centred_positions(rng):
    assert step_error(rng, config=CENTRED) < GOOD
    assert rollout_error(rng, config=CENTRED) < GOOD               # the centre moves with the predictions


def test_centred_checker_rejects_a_backward_that_forgets_the_centre_moves(rng):
    def forgets(d, cache):
        cache = list(cache)
        cache[5] = dataclasses.replace(cache[5], centre=False)     # forward subtracted the centre
        return sn.step_backward(d, tuple(cache))
    assert step_error(rng, forgets, CENTRED) > BAD


GEOMETRIC = dataclasses.replace(KINEMATIC, geometry=True)


def test_graph_step_gradients_with_the_edges_geometry(rng):
    assert step_error(rng, config=GEOMETRIC) < GOOD
    assert rollout_error(rng, config=GEOMETRIC) < GOOD             # the products move with the predictions


def test_geometry_checker_rejects_a_backward_that_forgets_the_products_depend_on_the_states(rng, monkeypatch):
    monkeypatch.setattr(sn, "edge_geometry_backward", lambda d, cache: 0.0)
    assert step_error(rng, config=GEOMETRIC) > BAD


def test_the_geometrys_rows_start_at_the_he_scale_of_their_own_fan_in():
    params = sn.init_params(dataclasses.replace(sn.CONFIGS["default"], geometry=True), np.random.default_rng(0))
    for t in sn.EDGE_TYPES:
        W = params[f"edge{t}.0.W"]                                 # (2C + GEOMETRY, H1)
        assert W[-sn.GEOMETRY:].std() == pytest.approx(np.sqrt(2 / sn.GEOMETRY), rel=0.1)
        assert W[:-sn.GEOMETRY].std() == pytest.approx(np.sqrt(2 / len(W)), rel=0.1)


def test_the_edges_geometry_is_the_products_worked_out_by_hand():
    """An agent at (1, 2) moving at (3, 0) and the obstacle at (4, 6): r = (3, 4), v = (3, 0) and
    u = -v, so r.r = 25, r.v = 9, r x v = -12, r.u = -9, r x u = 12; in units of a std of 2 and 3."""
    kind, graph = boids_layout(agents=1)
    last = np.zeros((1, len(kind), 4))
    last[0, 1] = [4, 6, 0, 0]                                      # the obstacle
    last[0, 2] = [1, 2, 3, 0]                                      # the agent
    scales = sn.Scales(np.zeros(4), np.array([2.0, 2.0, 3.0, 3.0]), np.ones(4), 1.0)
    g, _ = sn.edge_geometry_forward(last, graph, 2, scales)
    np.testing.assert_allclose(g[0, 0], [25 / 4, 9 / 6, -12 / 6, -9 / 6, 12 / 6], rtol=1e-12)


def test_the_edges_geometry_does_not_change_when_the_swarm_turns(rng):
    """Dot and cross products of vectors turned together stay as they are; the states themselves do not."""
    kind, graph = boids_layout(agents=3)
    scales = sn.Scales(np.zeros(4), np.array([2.0, 2.0, 3.0, 3.0]), np.ones(4), 1.0)
    last = rng.standard_normal((2, len(kind), 4))
    c, s = np.cos(0.7), np.sin(0.7)
    turn = np.array([[c, -s], [s, c]])
    turned = np.concatenate([last[..., :2] @ turn.T, last[..., 2:] @ turn.T], axis=-1)
    for t in sn.EDGE_TYPES:
        here, there = (sn.edge_geometry_forward(x, graph, t, scales)[0] for x in (last, turned))
        np.testing.assert_allclose(there, here, rtol=1e-10, atol=1e-12)
        assert not np.allclose(last, turned)


def test_centred_positions_make_the_change_the_same_wherever_the_swarm_is(rng):
    """Moving every node by one offset moves a centred model's predicted positions by that offset
    and leaves its velocities as they were; without centring the velocities change too."""
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(CENTRED, rng), random_scales(rng)
    window = rng.standard_normal((2, CENTRED.window, len(kind), 4))
    offset = np.array([7.0, -3.0])
    moved = window.copy()
    moved[..., :2] += offset
    here, there = (sn.step_forward(w, params, CENTRED, graph, scales)[0] for w in (window, moved))
    np.testing.assert_allclose(there[..., 2:], here[..., 2:], rtol=1e-10)
    np.testing.assert_allclose(there[..., :2] - here[..., :2], np.broadcast_to(offset, here[..., :2].shape), rtol=1e-10)
    here, there = (sn.step_forward(w, params, KINEMATIC, graph, scales)[0] for w in (window, moved))
    assert not np.allclose(there[..., 2:], here[..., 2:], rtol=1e-3)


ATTENTION = dataclasses.replace(TINY, aggregation="attention")


def test_graph_step_gradients_with_attention(rng):
    assert step_error(rng, config=ATTENTION) < GOOD               # random_params: the scores are not zero


def test_attention_checker_rejects_a_backward_that_holds_the_weights_fixed(rng, monkeypatch):
    def fixed_weights(d_gathered, cache):                          # forgets the gradient through the softmax
        graph, t, _, messages, weights, score = cache
        d_weighted = graph.into_destinations_backward(d_gathered, t, "sum")
        return d_weighted * weights[..., None], np.zeros_like(score)
    monkeypatch.setattr(sn, "gather_backward", fixed_weights)
    assert step_error(rng, config=ATTENTION) > BAD


def test_edge_softmax_weighs_each_agents_edges_to_one_and_survives_large_scores(rng):
    kind, graph = boids_layout(agents=4)
    for scale in (1.0, 1e4):                                       # exp(1e4) overflows without the max
        scores = rng.standard_normal((2, len(graph.src[3]))) * scale
        weights = sn.edge_softmax(scores, graph, 3)
        expected = np.zeros_like(scores)
        for a in range(4):                                         # the slow, obvious way
            mine = graph.dst[3] == a
            e = np.exp(scores[:, mine] - scores[:, mine].max(axis=1, keepdims=True))
            expected[:, mine] = e / e.sum(axis=1, keepdims=True)
        np.testing.assert_allclose(weights, expected, rtol=1e-12)
        np.testing.assert_allclose(graph.into_agents[3] @ weights[..., None], 1.0, rtol=1e-12)


def test_attention_with_a_zero_score_is_the_mean(rng):
    kind, graph = boids_layout(agents=4)
    messages = rng.standard_normal((2, len(graph.src[3]), 6))
    attended, _ = sn.gather_forward(messages, graph, 3, "attention", np.zeros(6))
    mean, _ = sn.gather_forward(messages, graph, 3, "mean")
    np.testing.assert_allclose(attended, mean, rtol=1e-12)
    assert not np.allclose(sn.gather_forward(messages, graph, 3, "attention", np.ones(6))[0], mean)


@pytest.mark.parametrize("aggregation, same", [("mean", True), ("attention", True), ("sum", False)])
def test_only_averages_are_the_same_for_a_swarm_of_identical_agents_of_any_size(rng, aggregation, same):
    """Agents that all have one history: with the mean (or any average, attention's too), each
    hears the same messages whatever their number, so a swarm of 3 and one of 10 predict the same;
    the sum (negative control) grows."""
    config = dataclasses.replace(TINY, aggregation=aggregation)
    params, scales = random_params(config, rng), random_scales(rng)
    history = rng.standard_normal((1, config.window, 1, 4))
    context = rng.standard_normal((1, config.window, 2, 4))
    predictions = []
    for agents in (3, 10):
        kind, graph = boids_layout(agents=agents)
        window = np.concatenate([context, np.repeat(history, agents, axis=2)], axis=2)   # (1, W, N, 4)
        out, _ = sn.step_forward(window, params, config, graph, scales)
        predictions.append(out[0, 0])
    assert np.allclose(predictions[0], predictions[1], rtol=1e-12) == same


# ---- a batch whose windows have different edges ----

def chase_layouts(rng, count, agents=4, hears=1):
    """`count` graphs of agents only, each agent hearing `hears` others at random (one: a chaser's)."""
    kind = np.full(agents, ep.AGENT)
    graphs = []
    for _ in range(count):
        edges = np.zeros((agents, agents), dtype=int)
        for i in range(agents):
            edges[rng.choice([j for j in range(agents) if j != i], hears, replace=False), i] = ep.AGENT_EDGE
        graphs.append(sn.Graph.build(kind, edges, dtype=np.float64))
    return graphs


@pytest.mark.parametrize("geometry", [False, True], ids=["pairs", "with-geometry"])
@pytest.mark.parametrize("aggregation", ["sum", "mean", "attention"])
def test_a_batch_graph_computes_what_each_window_computes_on_its_own(rng, aggregation, geometry):
    graphs = chase_layouts(rng, 3, hears=2)                         # two each: attention has a choice
    layout = np.array([0, 2, 1, 2, 0])
    batch_graph = sn.BatchGraph.from_edge_types(graphs[0].node_kind, np.stack([graphs[w].edge_type for w in layout]),
                                                dtype=np.float64)
    config = dataclasses.replace(TINY, aggregation=aggregation, geometry=geometry)
    params, scales = random_params(config, rng), random_scales(rng)
    window = rng.standard_normal((5, config.window, 4, 4))
    G = rng.standard_normal((5, 4, 4))
    out, cache = sn.step_forward(window, params, config, batch_graph, scales)
    d_window, grads = sn.step_backward(G, cache)
    alone = [sn.step_forward(window[b:b + 1], params, config, graphs[layout[b]], scales) for b in range(5)]
    backward = [sn.step_backward(G[b:b + 1], cache_b) for b, (_, cache_b) in enumerate(alone)]
    np.testing.assert_allclose(out, np.concatenate([o for o, _ in alone]), rtol=1e-12)
    np.testing.assert_allclose(d_window, np.concatenate([d for d, _ in backward]), rtol=1e-10, atol=1e-14)
    for name in grads:
        np.testing.assert_allclose(grads[name], sum(g[name] for _, g in backward), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("aggregation", ["sum", "mean", "attention"])
def test_a_batch_graph_with_context_edges_computes_what_each_window_computes_on_its_own(rng, aggregation):
    # Goal, obstacle and 4 agents; each window drops edges at random (robots.py's decentralised swarm).
    kind = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 4)
    full = ep.edge_types(kind)
    edge_type = np.where(rng.random((5,) + full.shape) < 0.6, full, ep.NO_EDGE)   # (5, N, N)
    graphs = [sn.Graph.build(kind, e, dtype=np.float64) for e in edge_type]
    from_edges = sn.BatchGraph.from_edge_types(kind, edge_type, dtype=np.float64)
    config = dataclasses.replace(TINY, aggregation=aggregation)
    params, scales = random_params(config, rng), random_scales(rng)
    window = rng.standard_normal((5, config.window, len(kind), 4))
    out, _ = sn.step_forward(window, params, config, from_edges, scales)
    alone = np.concatenate([sn.step_forward(window[b:b + 1], params, config, graphs[b], scales)[0] for b in range(5)])
    np.testing.assert_allclose(out, alone, rtol=1e-12)


def batch_graph_step_error(rng, backward=sn.step_backward):
    graphs = chase_layouts(rng, 2)
    graph = sn.BatchGraph.from_edge_types(graphs[0].node_kind, np.stack([graphs[w].edge_type for w in (0, 1, 1)]),
                                          dtype=np.float64)
    params, scales = random_params(TINY, rng), random_scales(rng)
    window = rng.standard_normal((3, TINY.window, 4, 4))
    G = rng.standard_normal((3, 4, 4))

    def loss():
        return np.sum(sn.step_forward(window, params, TINY, graph, scales)[0] * G)

    _, cache = sn.step_forward(window, params, TINY, graph, scales)
    d_window, grads = backward(G, cache)
    used = {name: params[name] for name in grads}                  # agents only: no goal or obstacle edges
    return worst_error(loss, {**used, "window": window}, {**grads, "window": d_window})


def test_graph_step_gradients_on_a_batch_graph(rng):
    assert batch_graph_step_error(rng) < GOOD


def test_batch_graph_checker_rejects_messages_whose_gradient_skips_the_destination(rng, monkeypatch):
    monkeypatch.setattr(sn.BatchGraph, "destinations_backward",
                        lambda self, d_edges, t: np.zeros((self.windows, len(self.agents), d_edges.shape[-1])))
    assert batch_graph_step_error(rng) > BAD


# ---- loss and penalty ----

def test_mse_gradient_and_value(rng):
    pred, target = rng.standard_normal((2, 3, 4, 4)), rng.standard_normal((2, 3, 4, 4))
    loss, d = sn.mse_forward(pred, target, 2.5)
    assert loss == pytest.approx(np.mean((pred - target) ** 2) / 2.5)
    assert gradcheck.relative_error(d, gradcheck.numerical_gradient(lambda: sn.mse_forward(pred, target, 2.5)[0], pred)) < GOOD
    wrong = d * 2.5                                                # forgets to divide by the skip
    assert gradcheck.relative_error(wrong, gradcheck.numerical_gradient(lambda: sn.mse_forward(pred, target, 2.5)[0], pred)) > BAD


def test_l2_penalty_gradient_and_what_it_covers(rng):
    params = random_params(TINY, rng)
    loss, grads = sn.l2_forward(params, 0.01)
    assert set(grads) == {n for n in params if n.endswith(".W") and n.startswith(("edge", "node"))}
    hidden = {n: params[n] for n in grads}
    assert worst_error(lambda: sn.l2_forward(params, 0.01)[0], hidden, grads) < GOOD
    half = {n: g / 2 for n, g in grads.items()}                   # forgets the 2 of d(w^2)/dw
    assert worst_error(lambda: sn.l2_forward(params, 0.01)[0], hidden, half) > BAD


# ---- the whole model through a 3-step rollout ----

def rollout_error(rng, backward=sn.rollout_backward, context=True, config=TINY):
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(config, rng), random_scales(rng)
    window = rng.standard_normal((2, config.window, len(kind), 4))
    future = rng.standard_normal((2, 3, len(kind), 4)) if context else None
    target = rng.standard_normal((2, 3, 3, 4))
    ctx = future[:, :, graph.context] if context else None

    def loss():
        predictions, _ = sn.rollout_forward(window, params, config, graph, scales, 3, ctx)
        return sn.mse_forward(predictions, target, scales.skip)[0]

    predictions, cache = sn.rollout_forward(window, params, config, graph, scales, 3, ctx)
    _, d_predictions = sn.mse_forward(predictions, target, scales.skip)
    d_window, grads = backward(d_predictions, cache)
    return worst_error(loss, {**params, "window": window}, {**grads, "window": d_window})


@pytest.mark.parametrize("context", [True, False], ids=["context-from-data", "context-carried"])
def test_rollout_gradients_through_three_steps(rng, context):
    assert rollout_error(rng, context=context) < GOOD


def test_rollout_checker_rejects_truncated_backpropagation(rng):
    def truncated(d_predictions, cache):
        """Every step on its own: the gradient never flows from a step into the one before it."""
        caches = cache[0]
        grads = {}
        for s, c in enumerate(caches):
            d_window, step_grads = sn.step_backward(d_predictions[:, s], c)
            for name, g in step_grads.items():
                grads[name] = grads.get(name, 0) + g
        return d_window, grads
    assert rollout_error(rng, truncated) > BAD


def test_rollout_feeds_each_prediction_back(rng):
    """Two 1-step calls, the second on the window the first produced, equal one 2-step rollout."""
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(TINY, rng), random_scales(rng)
    window = rng.standard_normal((2, TINY.window, len(kind), 4))
    both, _ = sn.rollout_forward(window, params, TINY, graph, scales, 2)
    first, _ = sn.rollout_forward(window, params, TINY, graph, scales, 1)
    following = window[:, -1].copy()
    following[:, graph.agents] = first[:, 0]
    second, _ = sn.rollout_forward(np.concatenate([window[:, 1:], following[:, None]], 1), params, TINY,
                                   graph, scales, 1)
    np.testing.assert_allclose(both[:, 1], second[:, 0], rtol=1e-12)


# ---- invariants ----

def test_swapping_two_agents_swaps_their_predictions(rng):
    kind, graph = boids_layout(agents=4)
    params, scales = random_params(sn.CONFIGS["default"], rng), random_scales(rng)
    window = rng.standard_normal((3, 7, len(kind), 4))
    a, b = graph.agents[0], graph.agents[2]
    swapped = window.copy()
    swapped[:, :, [a, b]] = window[:, :, [b, a]]
    out, _ = sn.rollout_forward(window, params, sn.CONFIGS["default"], graph, scales, 4)
    out_swapped, _ = sn.rollout_forward(swapped, params, sn.CONFIGS["default"], graph, scales, 4)
    np.testing.assert_allclose(out_swapped[:, :, [2, 1, 0, 3]], out, rtol=1e-10, atol=1e-12)
    assert not np.allclose(out_swapped, out)                       # the swap did change the input


@pytest.mark.parametrize("agents, obstacles", [(2, 0), (5, 1), (12, 4), (40, 2)])
def test_the_same_weights_run_on_any_swarm(rng, agents, obstacles):
    params = sn.init_params(sn.CONFIGS["default"], rng)
    kind, graph = boids_layout(agents, obstacles)
    graph = sn.Graph.build(kind, ep.edge_types(kind))
    window = rng.standard_normal((2, 7, len(kind), 4)).astype(np.float32)
    scales = sn.Scales(*(np.ones(4, np.float32),) * 3, 1.0)
    out, _ = sn.rollout_forward(window, params, sn.CONFIGS["default"], graph, scales, 2)
    assert out.shape == (2, 2, agents, 4) and out.dtype == np.float32 and np.isfinite(out).all()


def test_a_graph_of_agents_only_uses_only_agent_edges(rng):
    kind = np.zeros(5, dtype=int)
    graph = sn.Graph.build(kind, ep.edge_types(kind))
    assert len(graph.src[1]) == len(graph.src[2]) == 0 and len(graph.src[3]) == 20
    params = sn.init_params(sn.CONFIGS["default"], rng)
    scales = sn.Scales(*(np.ones(4, np.float32),) * 3, 1.0)
    window = rng.standard_normal((2, 7, 5, 4)).astype(np.float32)
    predictions, cache = sn.rollout_forward(window, params, sn.CONFIGS["default"], graph, scales, 2)
    _, grads = sn.rollout_backward(np.ones_like(predictions), cache)
    assert "edge1.0.W" not in grads and "edge3.0.W" in grads


def test_dropout_samples_differ_only_when_active(rng):
    config = dataclasses.replace(TINY, dropout=0.3)
    kind, graph = boids_layout()
    params, scales = random_params(config, rng), random_scales(rng)
    window = rng.standard_normal((2, config.window, len(kind), 4))
    run = lambda seed, active: sn.rollout_forward(window, params, config, graph, scales, 3,
                                                  rng=np.random.default_rng(seed), active=active)[0]
    assert not np.allclose(run(1, True), run(2, True))            # Monte-Carlo samples
    np.testing.assert_array_equal(run(1, False), run(2, False))   # deterministic inference
    np.testing.assert_array_equal(run(1, True), run(1, True))     # a sample is reproducible


# ---- optimizer ----

def test_adam_first_step_and_convergence():
    params = {"w": np.array([3.0, -2.0])}
    state = {}
    sn.adam_update(params, {"w": np.array([10.0, -0.5])}, state, lr=0.1)
    np.testing.assert_allclose(params["w"], [2.9, -1.9], rtol=1e-6)   # first step: lr * sign(g)
    for _ in range(2000):
        sn.adam_update(params, {"w": 2 * params["w"]}, state, lr=0.01)   # minimise |w|^2
    assert np.abs(params["w"]).max() < 1e-2


def test_adam_flushes_weights_that_decay_into_denormals():
    tiny = np.finfo(np.float32).tiny
    params = {"w": np.array([tiny * 0.5, 1.0, -tiny * 3], dtype=np.float32)}
    sn.adam_update(params, {"w": np.zeros(3, np.float32)}, {}, lr=0.1)
    assert params["w"][0] == 0 and params["w"][2] == np.float32(-tiny * 3) and params["w"][1] == 1.0


# ---- the ladder's configurations: no Conv1D (Kipf's Markovian decoder), no context ----

MARKOVIAN = dataclasses.replace(TINY, conv=())
NO_CONTEXT = dataclasses.replace(TINY, context=False)


def no_residual(d, cache):
    """A wrong backward for any configuration: it forgets the "last state +" of the residual."""
    d_window, grads = sn.step_backward(d, cache)
    d_window[:, -1, cache[6].agents] -= d
    return d_window, grads


@pytest.mark.parametrize("config", [MARKOVIAN, NO_CONTEXT, dataclasses.replace(MARKOVIAN, context=False)],
                         ids=["markovian", "no-context", "markovian-no-context"])
def test_the_ladders_configurations_have_correct_gradients_and_catch_a_wrong_one(rng, config):
    assert step_error(rng, config=config) < GOOD
    assert rollout_error(rng, config=config) < GOOD
    assert step_error(rng, no_residual, config) > BAD


def test_a_markovian_model_sees_only_the_last_state(rng):
    assert MARKOVIAN.window == 1 and not any(name.startswith("conv") for name in sn.init_params(MARKOVIAN, rng))
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(MARKOVIAN, rng), random_scales(rng)
    history = rng.standard_normal((2, 5, len(kind), 4))
    last = rng.standard_normal((2, 1, len(kind), 4))
    out, _ = sn.rollout_forward(last, params, MARKOVIAN, graph, scales, 2)
    again, _ = sn.rollout_forward(np.concatenate([history, last], 1)[:, -1:], params, MARKOVIAN, graph, scales, 2)
    np.testing.assert_array_equal(out, again)


def test_without_context_the_goal_and_obstacles_change_nothing(rng):
    kind, graph = boids_layout(agents=3)
    params, scales = random_params(NO_CONTEXT, rng), random_scales(rng)
    assert sorted({name.split(".")[0] for name in params if name.startswith("edge")}) == ["edge3"]
    window = rng.standard_normal((2, NO_CONTEXT.window, len(kind), 4))
    moved = window.copy()
    moved[:, :, graph.context] += 10 * rng.standard_normal((2, NO_CONTEXT.window, len(graph.context), 4))
    out, _ = sn.step_forward(window, params, NO_CONTEXT, graph, scales)
    out_moved, _ = sn.step_forward(moved, params, NO_CONTEXT, graph, scales)
    np.testing.assert_array_equal(out, out_moved)
    with_context = random_params(TINY, rng)                        # and with context they do
    a, _ = sn.step_forward(window, with_context, TINY, graph, scales)
    b, _ = sn.step_forward(moved, with_context, TINY, graph, scales)
    assert np.abs(a - b).max() > 1e-3


def test_a_config_refuses_no_edge_or_decoder_layers_and_a_context_centre_or_geometry_that_is_not_a_bool():
    for bad, message in (({"edge": ()}, "edge = ()"), ({"node": ()}, "node = ()"), ({"context": "no"}, "context = 'no'"),
                         ({"centre": 1}, "centre = 1"), ({"geometry": "yes"}, "geometry = 'yes'")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            dataclasses.replace(TINY, **bad).check()
