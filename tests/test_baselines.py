"""baselines.py: the ladder of Table II as configurations of SwarmNet, each trained on a small Boids
file and measured against constant velocity, and its command line."""
import dataclasses

import numpy as np
import pytest

import baselines as bl
import cli
import episodes as ep
import evaluation
import gradcheck
import sims
import swarmnet as sn

# Small widths so that every rung trains in seconds; the ladder changes only what its names say.
SMALL = sn.Config(conv=(8, 8, 8), edge=(32, 32), node=(32,), horizons=(1, 3, 5), epochs=(12, 6, 4),
                  batch=(64, 64, 64), lr=(2e-3, 2e-3, 1e-3))


@pytest.fixture(scope="module")
def boids():
    return ep.validate(sims.simulate("boids", 200, agents=4, steps=30, seed=21))


def test_each_rung_changes_only_what_its_name_says():
    base = sn.CONFIGS["default"]
    configs = {arch: bl.arch_config(arch, base) for arch in bl.ARCHS if arch not in ("lstm", "nri")}
    assert configs["swarmnet"] == base
    for arch, config in configs.items():
        assert (config.conv == ()) == (arch in ("decoder", "decoder-context"))
        assert config.context == (arch in ("decoder-context", "decoder-conv-context", "swarmnet"))
        curriculum = arch.startswith("swarmnet")
        assert (config.horizons == base.horizons) == curriculum and (config.horizons == (10,)) != curriculum
        same = dict(edge=config.edge, node=config.node, aggregation=config.aggregation, readout=config.readout,
                    input_noise=config.input_noise, weight_decay=config.weight_decay)
        assert same == dict(edge=base.edge, node=base.node, aggregation=base.aggregation, readout=base.readout,
                            input_noise=base.input_noise, weight_decay=base.weight_decay), arch


def test_nri_training_does_the_work_of_the_curriculum_it_replaces():
    base = sn.CONFIGS["default"]                                   # 10x1 + 5x3 + 3x5 + 3x10 = 70 window-steps
    config = bl.arch_config("decoder", base)
    assert (config.horizons, config.epochs, config.lr) == ((10,), (7,), (5e-4,))
    longer = dataclasses.replace(base, epochs=(20, 10, 6, 6))
    assert bl.arch_config("decoder-conv", longer).epochs == (14,)


@pytest.mark.parametrize("arch", list(bl.ARCHS))
def test_every_model_trains_and_beats_constant_velocity_at_five_steps(boids, arch):
    """Each kind of model learns from a small file in seconds. The NRI-trained rungs get more
    epochs and a faster rate than their default here: a budget this small is a few dozen steps."""
    config = bl.arch_config(arch, SMALL, (64,) if arch == "lstm" else None)
    if config.horizons == (bl.NRI_SEGMENT,):
        config = dataclasses.replace(config, epochs=(12,), lr=(2e-3,))
    if arch == "nri":
        config = dataclasses.replace(config, encoder=(32, 32))
    model = sn.train(boids, config, seed=0, log=lambda text: None)
    test = np.array(sn.training_files(model.info)[0]["split"]["test"])
    errors = evaluation.evaluate(model, boids, test, (5,))["horizons"][5]["ours"]
    assert errors["swarmnet"] < errors["constant_velocity"], errors


def test_the_command_line_trains_a_rung_evaluates_it_and_refuses_what_it_cannot_do(boids, tmp_path, capsys):
    data, out = str(tmp_path / "boids.npz"), str(tmp_path / "decoder.npz")
    ep.save(data, boids)
    assert bl.main(["train", "--arch", "decoder", "--data", data, "--out", out, "--edge", "16", "16",
                    "--node", "16", "--epochs", "1"]) == 0
    config = sn.load_checkpoint(out).config
    assert (config.conv, config.context, config.horizons, config.edge) == ((), False, (10,), (16, 16))
    capsys.readouterr()
    assert bl.main(["eval", "--model", out, "--data", data, "--steps", "5"]) == 0
    assert "constant velocity" in capsys.readouterr().out
    for argv, message in ((["train", "--data", data, "--out", out], "expected --arch and one of nri, lstm"),
                          (["train", "--arch", "lstm2", "--data", data, "--out", out], "--arch 'lstm2': expected"),
                          (["train", "--arch", "decoder", "--data", data, "--out", out, "--resume"],
                           "knows its own configuration")):
        with pytest.raises(SystemExit, match=message):
            bl.main(argv)
    bl.main(["archs"])
    listing = capsys.readouterr().out
    assert all(arch in listing for arch in bl.ARCHS) and "last state only; no context" in listing


# ---- the LSTM layer ----

GOOD, BAD = 1e-6, 1e-3


def lstm_error(backward, rng):
    B, T, C, H = 3, 5, 4, 6
    arrays = {"x": rng.standard_normal((B, T, C)), "Wx": rng.standard_normal((C, 4 * H)) * 0.5,
              "Wh": rng.standard_normal((H, 4 * H)) * 0.5, "b": rng.standard_normal(4 * H) * 0.5}
    G = rng.standard_normal((B, T, H))

    def loss():
        hs, _ = bl.lstm_forward(arrays["x"], arrays["Wx"], arrays["Wh"], arrays["b"])
        return np.sum(hs * G)

    _, cache = bl.lstm_forward(arrays["x"], arrays["Wx"], arrays["Wh"], arrays["b"])
    dx, dWx, dWh, db = backward(G, cache)
    analytic = {"x": dx, "Wx": dWx, "Wh": dWh, "b": db}
    return max(gradcheck.relative_error(analytic[k], gradcheck.numerical_gradient(loss, arrays[k])) for k in arrays)


def test_lstm_gradients_through_time():
    assert lstm_error(bl.lstm_backward, np.random.default_rng(3)) < GOOD


def test_lstm_checker_rejects_a_backward_that_cuts_the_cell_path():
    """A backward that believes the forget gate was shut (f = 0): no gradient flows along the cell
    from step t to t-1 (dc_{t-1} = f dc_t = 0), and none into the forget gate."""
    def cut(d_hs, cache):
        x, Wx, Wh, steps = cache
        steps = [(i, 0 * f, o, g, c_prev, h_prev, tanh_c) for i, f, o, g, c_prev, h_prev, tanh_c in steps]
        return bl.lstm_backward(d_hs, (x, Wx, Wh, steps))
    assert lstm_error(cut, np.random.default_rng(3)) > BAD


def test_an_lstm_step_is_the_textbook_cell():
    """One step by the equations, written out slowly, against lstm_forward."""
    rng = np.random.default_rng(4)
    x, Wx, Wh, b = rng.standard_normal((2, 1, 3)), rng.standard_normal((3, 8)), rng.standard_normal((2, 8)), rng.standard_normal(8)
    hs, _ = bl.lstm_forward(x, Wx, Wh, b)
    z = x[:, 0] @ Wx + b                                           # h_0 = c_0 = 0
    s = lambda v: 1 / (1 + np.exp(-v))
    c = s(z[:, 0:2]) * np.tanh(z[:, 6:8])                          # i * g (the forget gate meets c_0 = 0)
    np.testing.assert_allclose(hs[:, 0], s(z[:, 4:6]) * np.tanh(c), rtol=1e-12)


# ---- the LSTM model ----

def lstm_model_case(rng, readout="change"):
    kinds = (ep.GOAL, ep.OBSTACLE, ep.AGENT, ep.AGENT, ep.AGENT)
    config = bl.LSTMConfig(hidden=(5, 4), steps=4, nodes=kinds, readout=readout).check()
    graph = sn.Graph.build(np.array(kinds), ep.edge_types(np.array(kinds)), dtype=np.float64)
    params = {k: rng.standard_normal(v.shape) * 0.5 for k, v in sn.init_params(config, rng, np.float64).items()}
    scales = sn.Scales(rng.standard_normal(4) * 0.1, rng.uniform(0.5, 2.0, 4), rng.uniform(0.5, 1.5, 4), 1.3, dt=0.3)
    return config, graph, params, scales


def lstm_rollout_error(backward, readout="change"):
    rng = np.random.default_rng(5)
    config, graph, params, scales = lstm_model_case(rng, readout)
    window = rng.standard_normal((2, config.window, 5, 4))
    target = rng.standard_normal((2, 3, 3, 4))

    def loss():
        predictions, _ = sn.rollout_forward(window, params, config, graph, scales, 3)
        return sn.mse_forward(predictions, target, scales.skip)[0]

    predictions, cache = sn.rollout_forward(window, params, config, graph, scales, 3)
    d_window, grads = backward(sn.mse_forward(predictions, target, scales.skip)[1], cache)
    arrays, analytic = {**params, "window": window}, {**grads, "window": d_window}
    return max(gradcheck.relative_error(analytic[k], gradcheck.numerical_gradient(loss, arrays[k])) for k in arrays)


@pytest.mark.parametrize("readout", ["change", "kinematic"])
def test_lstm_model_gradients_through_a_rollout(readout):
    """Two stacked layers, three rollout steps: SwarmNet's rollout and loss around the LSTM step."""
    assert lstm_rollout_error(sn.rollout_backward, readout) < GOOD


def test_lstm_model_checker_rejects_a_backward_without_the_residual(monkeypatch):
    right = bl.LSTMConfig.step_backward

    def no_residual(d, cache):
        d_window, grads = right(d, cache)
        d_window[:, -1, cache[4].agents] -= d
        return d_window, grads
    monkeypatch.setattr(bl.LSTMConfig, "step_backward", staticmethod(no_residual))
    assert lstm_rollout_error(sn.rollout_backward) > BAD


def test_the_lstm_refuses_another_swarm_size_and_mixed_sizes(boids):
    config = bl.arch_config("lstm", SMALL, (8,)).for_data([boids])
    assert config.nodes == tuple(int(k) for k in boids["node_kind"]) and config.agents == 4
    params, scales = sn.init_params(config, np.random.default_rng(0)), sn.measure_scales(boids, np.arange(10))
    other = ep.validate(sims.simulate("boids", 2, agents=6, steps=30, seed=1))
    graph = sn.graph_groups(other)[0][0]
    window = other["states"][:, :config.window].astype(np.float32)
    with pytest.raises(ValueError, match="trained on a swarm of 4 agents .* these windows have 6 agents"):
        config.step_forward(window, params, graph, scales)
    with pytest.raises(ValueError, match="fixed swarm.*expected one"):
        bl.arch_config("lstm", SMALL).for_data([boids, other])


def test_an_lstm_checkpoint_round_trips_and_swarmnet_alone_names_what_can_read_it(boids, tmp_path):
    config = bl.arch_config("lstm", dataclasses.replace(SMALL, epochs=(1, 1, 1)), (8,))
    path = str(tmp_path / "lstm.npz")
    model = sn.train(boids, config, seed=0, out=path, log=lambda text: None)
    again = sn.load_checkpoint(path, bl.KINDS)
    assert type(again.config) is bl.LSTMConfig and again.config == model.config
    for name, value in model.params.items():
        np.testing.assert_array_equal(again.params[name], value)
    with pytest.raises(sn.CheckpointError, match="a model of kind 'lstm'.*baselines.py"):
        sn.load_checkpoint(path)


# ---- NRI's Gumbel-softmax and KL term ----

def test_gumbel_softmax_gradients_with_the_noise_held_fixed_and_a_wrong_one_caught():
    rng = np.random.default_rng(8)
    logits, noise, G = rng.standard_normal((6, 4)), bl.gumbel_noise(rng, (6, 4)), rng.standard_normal((6, 4))
    loss = lambda: np.sum(bl.gumbel_softmax_forward(logits, noise, 0.5)[0] * G)
    numeric = gradcheck.numerical_gradient(loss, logits)
    _, cache = bl.gumbel_softmax_forward(logits, noise, 0.5)
    assert gradcheck.relative_error(bl.gumbel_softmax_backward(G, cache), numeric) < GOOD
    forgets_tau = bl.gumbel_softmax_backward(G, cache) * 0.5          # the backward without the 1/tau
    assert gradcheck.relative_error(forgets_tau, numeric) > BAD


def test_hard_samples_are_one_hot_and_follow_the_categorical_distribution():
    rng = np.random.default_rng(9)
    logits = np.log(np.array([0.1, 0.2, 0.3, 0.4]))
    hard, cache = bl.gumbel_softmax_forward(np.broadcast_to(logits, (40000, 4)), bl.gumbel_noise(rng, (40000, 4)),
                                            0.5, hard=True)
    assert set(np.unique(hard)) == {0.0, 1.0} and (hard.sum(axis=1) == 1).all()
    np.testing.assert_allclose(hard.mean(axis=0), [0.1, 0.2, 0.3, 0.4], atol=0.01)   # the Gumbel-max trick
    soft = cache[0]
    np.testing.assert_allclose(soft.sum(axis=1), 1.0)


def test_kl_gradients_against_central_differences_and_known_values():
    rng = np.random.default_rng(10)
    logits = rng.standard_normal((5, 3, 4))
    prior = np.log(np.array([0.7, 0.1, 0.1, 0.1]))
    for log_prior in (None, prior):
        value, cache = bl.kl_forward(logits, log_prior)
        numeric = gradcheck.numerical_gradient(lambda: bl.kl_forward(logits, log_prior)[0], logits)
        assert gradcheck.relative_error(bl.kl_backward(1.0, cache), numeric) < GOOD
    q, _, _ = cache
    assert gradcheck.relative_error(bl.kl_backward(1.0, cache) + q / q.size, numeric) > BAD   # a stray term caught
    assert bl.kl_forward(np.zeros((2, 4)))[0] == pytest.approx(0.0, abs=1e-15)        # q = prior: no divergence
    sure = np.array([[30.0, 0, 0, 0]])                                                  # q = one-hot
    assert bl.kl_forward(sure)[0] == pytest.approx(np.log(4), rel=1e-9)


# ---- hostile input ----

def test_bad_baseline_commands_are_refused_with_what_was_expected(boids, tmp_path, capsys):
    data, other = str(tmp_path / "boids.npz"), str(tmp_path / "six.npz")
    ep.save(data, boids)
    ep.save(other, ep.validate(sims.simulate("boids", 12, agents=6, steps=30, seed=2)))
    for argv, message in (
            (["train", "--arch", "lstm", "--lstm-hidden", "0", "--data", data, "--out", "m.npz"],
             "--lstm-hidden 0: expected one or more LSTM widths >= 1"),
            (["train", "--arch", "decoder", "--lstm-hidden", "8", "--data", data, "--out", "m.npz"],
             "--lstm-hidden is the LSTM's; --arch decoder has none"),
            (["train", "--arch", "nri", "--edge-types", "1", "--data", data, "--out", "m.npz"],
             "--edge-types 1: expected a whole number of edge types >= 2"),
            (["train", "--arch", "decoder", "--soft", "--data", data, "--out", "m.npz"],
             "--edge-types, --soft, --encoder-window, --skip-first, --prior are NRI.s; --arch decoder has none"),
            (["eval", "--arch", "lstm", "--model", "m.npz", "--data", data], "2"),       # argparse: not eval's
            (["train", "--resume", "--arch", "lstm", "--data", data, "--out", "m.npz"], "make a new model")):
        with pytest.raises(SystemExit, match=message):
            bl.main(argv)
    lstm = str(tmp_path / "lstm.npz")
    small = ["--edge", "8", "--node", "8", "--horizons", "1", "--epochs", "1", "--lstm-hidden", "8"]
    assert bl.main(["train", "--arch", "lstm", "--data", data, other, "--out", lstm] + small) == 2
    assert "baselines.py: error: the LSTM reads a fixed swarm" in capsys.readouterr().err
    assert bl.main(["train", "--arch", "lstm", "--data", data, "--out", lstm] + small) == 0
    capsys.readouterr()
    assert bl.main(["eval", "--model", lstm, "--data", other, "--steps", "5"]) == 2
    assert "it reads a fixed number of nodes" in capsys.readouterr().err
    assert cli.main(["eval", "--model", lstm, "--data", data, "--steps", "5"]) == 2
    err = capsys.readouterr().err
    assert "swarmnet.py: error: " in err and "a model of kind 'lstm'" in err and "baselines.py reads" in err
    assert bl.main(["eval", "--model", lstm, "--data", data, "--steps", "5"]) == 0
    assert "\nLSTM " in capsys.readouterr().out                    # its row is named after it


# ---- Kipf's NRI ----

def nri_case(rng, **fields):
    kinds = np.array([ep.GOAL, ep.OBSTACLE, ep.AGENT, ep.AGENT, ep.AGENT])
    config = bl.NRIConfig(types=3, encoder=(5, 4), edge=(4, 3), node=(4,), steps=3, **fields).check()
    graph = sn.Graph.build(kinds, ep.edge_types(kinds), dtype=np.float64)
    params = {k: rng.standard_normal(v.shape) * 0.5 for k, v in sn.init_params(config, rng, np.float64).items()}
    scales = sn.Scales(rng.standard_normal(4) * 0.1, rng.uniform(0.5, 2.0, 4), rng.uniform(0.5, 1.5, 4), 1.3, dt=0.3)
    return config, graph, params, scales


def nri_error(**fields):
    """NRI through a 3-step rollout with the Gumbel noise held fixed (a fresh generator of the same
    seed for every evaluation), the loss = normalised MSE + the KL term."""
    rng = np.random.default_rng(6)
    config, graph, params, scales = nri_case(rng, **fields)
    window = rng.standard_normal((2, config.window, 5, 4))
    target = rng.standard_normal((2, 3, 3, 4))

    def run():
        predictions, cache = sn.rollout_forward(window, params, config, graph, scales, 3, rng=np.random.default_rng(1))
        loss, d_predictions = sn.mse_forward(predictions, target, scales.skip)
        return loss + sn.rollout_penalty(cache), d_predictions, cache

    _, d_predictions, cache = run()
    d_window, grads = sn.rollout_backward(d_predictions, cache, 1.0)
    arrays, analytic = {**params, "window": window}, {**grads, "window": d_window}
    assert set(grads) == set(params)                               # no pseudo-weight left over
    return max(gradcheck.relative_error(analytic[k], gradcheck.numerical_gradient(lambda: run()[0], arrays[k])) for k in arrays)


def test_nri_gradients_through_encoder_gumbel_softmax_decoder_and_kl():
    assert nri_error(hard=False, kl_weight=0.7) < GOOD


def test_nri_gradients_with_a_no_edge_type_and_a_sparse_prior():
    """Type 0 carries no message (it has no weights), and the KL term is taken to the given prior."""
    config = nri_case(np.random.default_rng(0), skip_first=True, prior=(0.6, 0.3, 0.1))[0]
    assert "edge_type0.0.W" not in config.layout() and "edge_type1.0.W" in config.layout()
    assert nri_error(hard=False, kl_weight=0.7, skip_first=True, prior=(0.6, 0.3, 0.1)) < GOOD


def test_nri_penalty_is_the_kl_to_its_own_prior():
    rng = np.random.default_rng(3)
    logits = rng.standard_normal((2, 12, 3))
    q = bl.softmax(logits)
    for prior in ((), (0.6, 0.3, 0.1)):
        config = bl.NRIConfig(types=3, prior=prior, kl_weight=0.5).check()
        p = np.array(prior) if prior else np.full(3, 1 / 3)
        by_hand = 0.5 * np.mean(np.sum(q * np.log(q / p), axis=-1))
        assert config.penalty((None, None, logits)) == pytest.approx(by_hand, rel=1e-12)


def test_nri_checker_rejects_a_decoder_that_sends_no_gradient_to_the_edges(monkeypatch):
    right = bl.NRIDecoder.step_backward

    def no_edges(self, d, cache):
        d_window, grads = right(self, d, cache)
        grads["nri.edges"] = 0 * grads["nri.edges"]
        return d_window, grads
    monkeypatch.setattr(bl.NRIDecoder, "step_backward", no_edges)
    assert nri_error(hard=False, kl_weight=0.7) > BAD


def test_nri_edge_posteriors_sum_to_one_and_hard_samples_are_one_hot():
    rng = np.random.default_rng(7)
    config, graph, params, scales = nri_case(rng)
    window = rng.standard_normal((4, config.window, 5, 4))
    decoder, (c_encoder, c_gumbel, logits) = config.rollout_begin(window, params, graph, scales, np.random.default_rng(2))
    assert logits.shape == (4, 3 * 4, 3)                           # every other node into each of 3 agents
    posterior = bl.softmax(logits)
    np.testing.assert_allclose(posterior.sum(axis=-1), 1.0, rtol=1e-12)
    assert set(np.unique(decoder.edges)) == {0.0, 1.0} and (decoder.edges.sum(axis=-1) == 1).all()
    inferred, _ = config.rollout_begin(window, params, graph, scales)      # no noise: the most likely type
    np.testing.assert_array_equal(inferred.edges.argmax(-1), logits.argmax(-1))


def test_nri_trains_from_the_command_line_with_its_own_flags_and_its_checkpoint_reads_back(boids, tmp_path):
    data, out = str(tmp_path / "boids.npz"), str(tmp_path / "nri.npz")
    ep.save(data, boids)
    assert bl.main(["train", "--arch", "nri", "--edge-types", "2", "--soft", "--data", data, "--out", out,
                    "--edge", "8", "8", "--node", "8", "--epochs", "1"]) == 0
    model = sn.load_checkpoint(out, bl.KINDS)
    assert type(model.config) is bl.NRIConfig
    assert (model.config.types, model.config.hard, model.config.horizons) == (2, False, (10,))
    assert "enc.out.W" in model.params and model.params["enc.out.W"].shape[-1] == 2
    longer = str(tmp_path / "nri12.npz")
    assert bl.main(["train", "--arch", "nri", "--edge-types", "2", "--encoder-window", "12", "--skip-first",
                    "--prior", "0.75", "0.25", "--data", data, "--out", longer, "--edge", "8", "--node", "8",
                    "--epochs", "1"]) == 0
    config = sn.load_checkpoint(longer, bl.KINDS).config
    assert (config.window, config.skip_first, config.prior) == (12, True, (0.75, 0.25))
    assert model.params["enc1.0.W"].shape[0] == 4 * 7 and sn.load_checkpoint(longer, bl.KINDS).params["enc1.0.W"].shape[0] == 4 * 12


# ---- NRI's edge accuracy ----

def test_edge_accuracy_against_a_known_graph_under_either_labelling(monkeypatch, tmp_path, capsys):
    """An encoder that outputs the true graph scores 1 whichever type it calls "chase"; one that
    calls every edge the same type scores the larger class's share; the counts add up."""
    data = ep.validate(sims.simulate("chaser", 6, agents=4, steps=12, seed=0))
    ring = np.zeros((4, 4), dtype=np.int8)
    ring[[1, 2, 3, 0], [0, 1, 2, 3]] = 1                           # [target, chaser]: i chases i+1 (mod 4)
    assert (data["edge_type"][~np.eye(4, dtype=bool)] != 0).all()  # a chaser file lets everyone see everyone
    data = {**data, "chase_graph": np.broadcast_to(ring, (6, 4, 4))}
    config = bl.NRIConfig(types=2, encoder=(4,), edge=(4,), node=(4,), steps=3, horizons=(1,), epochs=(1,),
                          batch=(8,), lr=(1e-3,))
    model = sn.Model(sn.init_params(config, np.random.default_rng(0)), config, sn.measure_scales(data, np.arange(6)))
    full = bl.full_graph(sn.Graph.build(data["node_kind"], ep.edge_types(data["node_kind"])), 4)
    true = (ring[full.src[3], full.agents[full.dst[3]]] != 0).astype(float)   # (E,) one chase edge into each agent
    assert true.sum() == 4 and len(true) == 12
    for logits_of_type_1, expected in ((true, 1.0), (1 - true, 1.0), (np.zeros(12), 8 / 12)):
        def fake(self, window, params, graph, scales, rng=None, active=False, on=logits_of_type_1):
            logits = np.stack([np.zeros_like(on), 2 * on - 0.5], axis=-1)     # type 1 where `on`
            return None, (None, None, np.broadcast_to(logits, (len(window),) + logits.shape))
        monkeypatch.setattr(bl.NRIConfig, "rollout_begin", fake)
        result = bl.edge_accuracy(model, data, np.arange(6))
        assert result["accuracy"] == pytest.approx(expected), result
        assert result["edges"] == 12 * result["windows"] and result["majority"] == pytest.approx(8 / 12)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="edge accuracy is NRI's: this checkpoint holds a 'swarmnet' model"):
        bl.edge_accuracy(sn.Model(sn.init_params(SMALL, np.random.default_rng(0)), SMALL, model.scales), data, [0])
    path, file = str(tmp_path / "nri.npz"), str(tmp_path / "chaser.npz")
    sn.save_checkpoint(path, model)
    ep.save(file, data)
    assert bl.main(["edges", "--model", path, "--data", file]) == 0
    assert "edge accuracy" in capsys.readouterr().out
    without = {k: v for k, v in data.items() if k != "chase_graph"}   # then edge_type is the truth: all edges
    assert bl.edge_accuracy(model, without, np.arange(6))["true_share"] == 1.0


def test_an_nri_config_refuses_what_no_nri_can_be():
    for bad, message in (({"tau": 0.0}, "tau = 0.0: expected a temperature > 0"),
                         ({"kl_weight": -1.0}, "kl_weight = -1.0: expected a number >= 0"),
                         ({"types": 1}, "types = 1: expected a whole number of edge types >= 2"),
                         ({"aggregation": "attention"}, "aggregation = 'attention': expected sum or mean"),
                         ({"centre": True}, "centre = True: expected False"),
                         ({"geometry": True}, "geometry = True: expected False"),
                         ({"conv": (4,)}, "conv = (4,): expected none (NRI's decoder is Markovian)"),
                         ({"types": 2, "prior": (0.5, 0.4)}, "prior = (0.5, 0.4): expected 2 probabilities"),
                         ({"steps": 0}, "steps = 0: expected the encoder's window")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            bl.NRIConfig(**bad).check()


def test_a_training_record_says_whether_the_positions_were_centred_and_the_edges_geometry_given():
    default = sn.CONFIGS["default"]
    assert "centre" not in bl.describe(default) and "geometry" not in bl.describe(default)
    assert "positions about the swarm's centre" in bl.describe(dataclasses.replace(default, centre=True))
    assert "each edge's geometry" in bl.describe(dataclasses.replace(default, geometry=True))


@pytest.mark.parametrize("option", ["centre", "geometry"])
def test_an_lstm_config_refuses_swarmnets_options_it_would_ignore(option):
    with pytest.raises(ValueError, match=f"{option} = True: expected False"):
        bl.LSTMConfig(**{option: True}).check()


def test_the_edge_probe_reads_the_chase_graph_when_told_it_and_not_a_shuffled_one():
    """NRI's encoder trained with the answer finds who chases whom; trained with the graphs of
    other episodes (labels unrelated to what it sees) it can do no better than the base rate."""
    chaser = ep.validate(sims.simulate("chaser", 60, agents=5, seed=3))
    config = bl.NRIConfig(steps=10, encoder=(32, 32))
    told = bl.edge_probe(chaser, config, iterations=300, log=lambda t: None)
    assert told["majority"] == pytest.approx(0.75, abs=0.02)
    assert told["accuracy"] > 0.9                                     # 0.967 when written
    shuffled = {**chaser, "chase_graph": np.roll(chaser["chase_graph"], 1, axis=0)}
    blind = bl.edge_probe(shuffled, config, iterations=300, log=lambda t: None)
    assert blind["accuracy"] < 0.82


def test_a_markovian_model_is_measured_on_the_same_windows_and_against_the_same_b_as_swarmnet(boids):
    """The authors' b is the change inside the paper's 7 input states, whatever the model reads:
    with the model's own window a Markovian model's would be 0 (no change inside one state)."""
    tables = []
    for arch in ("decoder", "swarmnet"):
        config = bl.arch_config(arch, SMALL)
        model = sn.Model(sn.init_params(config, np.random.default_rng(0)), config,
                         sn.measure_scales(boids, np.arange(len(boids["states"]))), {})
        tables.append(evaluation.evaluate(model, boids, np.arange(4), (5,)))
    markovian, swarmnet = (t["horizons"][5] for t in tables)
    assert markovian["windows"] == swarmnet["windows"]
    assert markovian["authors"]["skip"] == swarmnet["authors"]["skip"] > 0.01
    for convention in ("ours", "authors"):
        for baseline in ("copy_last", "constant_velocity"):
            assert markovian[convention][baseline] == swarmnet[convention][baseline]
        assert markovian[convention]["swarmnet"] < 100                # an untrained model, near the copy baseline
