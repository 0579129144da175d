"""SwarmNet+: stochastic futures from Monte-Carlo dropout and input noise."""
import dataclasses

import numpy as np
import pytest

import cli
import episodes as ep
import sampling
import sims
import swarmnet as sn

SMALL = sn.Config(conv=(8, 8, 8), edge=(16, 16), node=(16,), dropout=0.3, horizons=(1,), epochs=(1,),
                  batch=(64,), lr=(1e-3,))
# One float32 rollout against the same rollout at another place in a batch: float32's rounding
# (1.2e-7), grown by the steps of the rollout; a dropout mask or input noise moves it by ~1e-1.
FLOAT32_ROLLOUT = dict(rtol=2e-4, atol=1e-4)


@pytest.fixture(scope="module")
def case():
    data = ep.validate(sims.simulate("boids", 4, steps=40, seed=2))
    rng = np.random.default_rng(0)
    params = sn.init_params(SMALL, rng)
    params["out.W"] = params["out.W"] * 100                        # a read-out that moves the swarm
    scales = sn.measure_scales(data, np.arange(4))
    return data, sn.Model(params, SMALL, scales, {})


def files_for_cli(tmp_path, data, model, name):
    """The episode file and the checkpoint the command line reads: (data path, model path)."""
    path, model_path = str(tmp_path / f"{name}.npz"), str(tmp_path / "plus.npz")
    ep.save(path, data)
    sn.save_checkpoint(model_path, sn.Model(model.params, model.config, model.scales, {"history": []}))
    return path, model_path


def test_without_dropout_or_noise_every_sample_is_the_deterministic_rollout(case):
    data, model = case
    plain = sn.Model(model.params, dataclasses.replace(SMALL, dropout=0.0), model.scales, {})
    futures, truth, graph = sampling.sample_episode(plain, data, 1, 2, 20, 6, np.random.default_rng(1))
    assert futures.shape == (6, 20, 5, 4) and truth.shape == (20, 5, 4)
    # Equal to float32's rounding, not bit for bit: the BLAS kernel may round a sample's row by its
    # place in the batch (under OPENBLAS_CORETYPE=Haswell up to 2.5e-5 relative after 20 steps).
    np.testing.assert_allclose(futures, np.broadcast_to(futures[:1], futures.shape), **FLOAT32_ROLLOUT)
    window, future = sn.gather(np.asarray(data["states"]), np.array([[1, 2]]), SMALL.window, 20)
    rollout, _ = sn.rollout_forward(window, plain.params, plain.config, graph, plain.scales, 20,
                                    future[:, :, graph.context], keep=False)
    np.testing.assert_allclose(futures[0], rollout[0], **FLOAT32_ROLLOUT)   # a batch of 6 against one of 1
    same, _, _ = sampling.sample_episode(model, data, 1, 2, 20, 6, np.random.default_rng(1), dropout=False)
    np.testing.assert_array_equal(same, futures)                   # dropout=False: the same


@pytest.mark.parametrize("source", ["dropout", "input noise"])
def test_the_spread_of_the_futures_grows_with_the_horizon(case, source):
    data, model = case
    noise, dropout = (0.0, True) if source == "dropout" else (1.0, False)
    futures, _, _ = sampling.sample_episode(model, data, 0, 0, 30, 200, np.random.default_rng(2), noise, dropout)
    spread = futures[..., :2].std(axis=0).mean(axis=(1, 2))        # (P,)
    assert 0 < spread[0] < spread[4] < spread[29]


class Recorder:
    """A Generator that keeps every array it draws."""
    def __init__(self, seed):
        self.rng, self.draws = np.random.default_rng(seed), []

    def random(self, shape, dtype=np.float64):
        self.draws.append(self.rng.random(shape, dtype=dtype))
        return self.draws[-1]

    def standard_normal(self, shape):
        self.draws.append(self.rng.standard_normal(shape))
        return self.draws[-1]


class Replay:
    """Gives back recorded draws in order, or sample i's slice of each (its row of the batch)."""
    def __init__(self, draws, sample=None):
        self.draws, self.sample = iter(draws), sample

    def _next(self, shape):
        draw = next(self.draws)
        draw = draw if self.sample is None else draw[self.sample:self.sample + 1]
        assert draw.shape == tuple(shape)
        return draw

    def random(self, shape, dtype=np.float64):
        return self._next(shape).astype(dtype)

    def standard_normal(self, shape):
        return self._next(shape)


def test_the_vectorised_samples_equal_separate_rollouts_given_the_same_masks_and_noise(case):
    data, model = case
    recorder = Recorder(3)
    batched, _, _ = sampling.sample_episode(model, data, 2, 1, 12, 5, recorder, input_noise=0.5)
    assert len(recorder.draws) > 12 and all(len(d) == 5 for d in recorder.draws)   # every draw is per sample
    again, _, _ = sampling.sample_episode(model, data, 2, 1, 12, 5, Replay(recorder.draws), input_noise=0.5)
    np.testing.assert_array_equal(again, batched)
    for i in range(5):
        alone, _, _ = sampling.sample_episode(model, data, 2, 1, 12, 1, Replay(recorder.draws, i), input_noise=0.5)
        np.testing.assert_allclose(alone[0], batched[i], rtol=1e-5, atol=1e-5)
    assert not np.allclose(batched[0], batched[1])


def test_cli_sample_draws_the_futures_and_saves_them(case, tmp_path, capsys):
    data, model = case
    path, model_path = files_for_cli(tmp_path, data, model, "boids")
    out = tmp_path / "futures.png"
    argv = ["sample", "--model", model_path, "--data", path, "--episode", "1", "--samples", "20", "--steps", "25",
            "--input-noise", "0.5", "--out", str(out)]
    assert cli.main(argv) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = np.load(tmp_path / "futures.npz")
    assert saved["samples"].shape == (20, 25, 5, 4) and saved["truth"].shape == (25, 5, 4)
    assert float(saved["input_noise"]) == 0.5 and float(saved["dropout"]) == SMALL.dropout
    capsys.readouterr()
    for extra, message in ((["--highlight", "0", "0"], "--highlight 0 0: expected two different agents"),
                           (["--start", "30"], "--start 30 and --steps 25: a window of 7 and 25 steps must fit"),
                           (["--samples", "0"], "--samples 0: expected a whole number >= 1"),
                           (["--input-noise", "-1"], "--input-noise -1.0: expected a standard deviation")):
        assert cli.main(argv + extra) == 2
        assert message in capsys.readouterr().err, extra


# ---- calibration scores, on cases with a known answer ----

def test_a_gaussian_sampler_covers_gaussian_truths_at_its_levels_and_a_narrow_one_does_not():
    rng = np.random.default_rng(4)
    samples, truths = rng.standard_normal((4000, 3)), rng.standard_normal((4000, 3))
    for level in (0.5, 0.9):
        np.testing.assert_allclose(sampling.interval_coverage(samples, truths, level), level, atol=0.03)
    narrow = sampling.interval_coverage(0.5 * samples, truths, 0.9)          # too sure of itself
    np.testing.assert_allclose(narrow, 0.59, atol=0.03)               # P(|Z| < 0.5 * 1.645) = 0.589


def test_crps_against_the_closed_form_for_a_gaussian_and_the_absolute_error_for_a_point():
    from scipy.stats import norm
    rng = np.random.default_rng(5)
    sigma, y = 2.0, np.array([-1.0, 0.0, 3.0])
    samples = sigma * rng.standard_normal((20000, 3))
    z = y / sigma
    exact = sigma * (z * (2 * norm.cdf(z) - 1) + 2 * norm.pdf(z) - 1 / np.sqrt(np.pi))
    np.testing.assert_allclose(sampling.crps(samples, y[None]), exact, rtol=0.02)
    point = np.full((7, 3), 0.5)
    np.testing.assert_allclose(sampling.crps(point, y[None]), np.abs(0.5 - y), rtol=1e-12)
    pairs = np.abs(samples[:300, None] - samples[None, :300]).mean(axis=(0, 1))      # E|X - X'| by brute force
    np.testing.assert_allclose(np.abs(samples[:300, None] - y[None, None]).mean(axis=(0, 1)) - pairs / 2,
                               sampling.crps(samples[:300], y[None]), rtol=1e-9)
    truths = sigma * rng.standard_normal((1000, 3))                  # over draws of the truth, a proper
    right = sampling.crps(samples[:1000], truths)                          # score prefers the right spread
    assert (right < sampling.crps(3 * samples[:1000], truths)).all() and (right < sampling.crps(0.3 * samples[:1000], truths)).all()


def test_the_energy_score_is_the_crps_in_one_dimension_and_the_distance_for_a_point():
    rng = np.random.default_rng(6)
    samples, truths = rng.standard_normal((300, 4, 1)), rng.standard_normal((5, 4, 1))
    np.testing.assert_allclose(sampling.energy_score(samples, truths), sampling.crps(samples[..., 0], truths[..., 0]), rtol=1e-9)
    point, truth = np.zeros((3, 2)), np.array([[3.0, 4.0]])
    assert sampling.energy_score(point[:, None], truth[:, None])[0] == pytest.approx(5.0)


def test_wasserstein_matches_scipy_and_is_zero_for_the_same_samples():
    from scipy.stats import wasserstein_distance
    rng = np.random.default_rng(7)
    a, b = rng.standard_normal((500, 3)), 1 + 2 * rng.standard_normal((500, 3))
    ours = sampling.wasserstein(a, b)
    np.testing.assert_allclose(ours, [wasserstein_distance(a[:, i], b[:, i]) for i in range(3)], rtol=1e-12)
    np.testing.assert_array_equal(sampling.wasserstein(a, a[::-1]), 0.0)
    with pytest.raises(ValueError, match="as many samples as truths"):
        sampling.wasserstein(a, b[:10])


# ---- calibrate: SwarmNet+ against the simulator's continuations ----

@pytest.fixture(scope="module")
def noisy():
    return ep.validate(sims.simulate("boids", 6, steps=40, seed=3, noise=sims.Noise(perception=1.0, motor=1.0)))


def test_cli_sample_draws_the_simulators_own_continuations_beside_the_samples(case, noisy, tmp_path):
    _, model = case
    path, model_path = files_for_cli(tmp_path, noisy, model, "noisy")
    out = tmp_path / "futures.png"
    assert cli.main(["sample", "--model", model_path, "--data", path, "--episode", "2", "--start", "3", "--samples",
                    "10", "--steps", "30", "--continuations", "40", "--seed", "5", "--out", str(out)]) == 0
    saved = np.load(tmp_path / "futures.npz")
    expected = sims.continuations(noisy, 2, 3 + model.config.window - 1, 30, 40, seed=6)[:, :, 2:]
    np.testing.assert_array_equal(saved["continuations"], expected)
    assert saved["continuations"].std(axis=0)[-1].min() > 0       # noisy: the 40 futures differ
    assert cli.main(["sample", "--model", model_path, "--data", path, "--continuations", "-1",
                    "--out", str(out)]) == 2


def test_a_sampler_that_draws_from_the_simulator_itself_is_calibrated(case, noisy, monkeypatch):
    _, model = case
    W = model.config.window

    def simulator(model, data, episode, start, steps, samples, rng, input_noise=0.0, dropout=True):
        futures = sims.continuations(data, episode, start + W - 1, steps, samples, seed=int(rng.integers(1 << 30)))
        return futures[:, :, 2:], None, None                       # the agents (goal and obstacle first)
    monkeypatch.setattr(sampling, "sample_episode", simulator)
    scores = sampling.calibration(model, noisy, np.arange(6), windows=3, samples=100, steps=30, log=lambda t: None)
    for name in sampling.SAMPLERS:
        assert scores[name]["coverage50"].shape == (30, 4) and scores[name]["energy"].shape == (30,)
        assert abs(scores[name]["coverage50"][5:].mean() - 0.5) < 0.06, name
        assert abs(scores[name]["coverage90"][5:].mean() - 0.9) < 0.04, name


def test_cli_calibrate_compares_the_four_samplers(case, noisy, tmp_path, capsys):
    _, model = case
    path, model_path = files_for_cli(tmp_path, noisy, model, "noisy")
    argv = ["calibrate", "--model", model_path, "--data", path, "--windows", "3", "--samples", "20", "--steps", "30"]
    assert cli.main(argv + ["--json"]) == 0
    scores = __import__("json").loads(capsys.readouterr().out)
    assert set(scores) == set(sampling.SAMPLERS)
    assert np.shape(scores["both"]["crps"]) == (30, 4) and np.shape(scores["both"]["wasserstein"]) == (2,)
    assert np.all(np.asarray(scores["deterministic"]["coverage90"])[1:] < 0.05)   # a point covers (almost) nothing
    assert np.mean(scores["input noise"]["coverage90"]) > np.mean(scores["deterministic"]["coverage90"])
    assert cli.main(argv) == 0
    assert "deterministic" in capsys.readouterr().out
    trained = sn.Model(model.params, model.config, model.scales,
                       {"history": [], "data": sn.fingerprint(noisy), "split": sn.split_episodes(6, 0)})
    trained.info["split"] = {k: v.tolist() for k, v in trained.info["split"].items()}
    sn.save_checkpoint(model_path, trained)
    assert cli.main(argv + ["--split", "val"]) == 0
    assert "its 1 held-out validation episodes" in capsys.readouterr().out
    assert cli.main(argv + ["--steps", "12"]) == 0                   # shorter than step 30: W1 at the last step
    assert "W1 x, y at step 12" in capsys.readouterr().out
    assert cli.main(argv + ["--samples", "1"]) == 2
    assert "--samples 1: expected a whole number >= 2" in capsys.readouterr().err


def test_the_plus_configuration_is_the_default_with_dropout():
    assert sn.CONFIGS["plus"] == dataclasses.replace(sn.CONFIGS["default"], dropout=0.2)
