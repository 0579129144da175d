"""sampling.py: SwarmNet+, many possible futures of one window, and how good they are.

SwarmNet+ keeps dropout on at prediction time (Monte-Carlo dropout) and may add noise to its inputs;
S futures are the batch axis of one rollout, not S rollouts, and `calibration` scores them against
the simulator's own noisy continuations of the same state.
"""
import time

import numpy as np

import sims
import swarmnet as sn


def sample_futures(model, window, graph, steps, samples, rng, context=None, input_noise=0.0, dropout=True):
    """`samples` stochastic rollouts of one window (W, N, 4), context (P, N - A, 4) as for rollout_forward:
    dropout on if the model has it and `dropout`, and N(0, input_noise^2) (arena units) on what it sees
    at every step. -> (S, P, A, 4); with neither, every sample is the deterministic rollout."""
    batch = np.repeat(window[None], samples, axis=0)               # (S, W, N, 4)
    given = None if context is None else np.repeat(context[None], samples, axis=0)
    active = bool(dropout) and model.config.dropout > 0
    predictions, _ = sn.rollout_forward(batch, model.params, model.config, graph, model.scales, steps, given,
                                        rng=rng, active=active, keep=False, input_noise=input_noise)
    return predictions


def sample_episode(model, data, episode, start, steps, samples, rng, input_noise=0.0, dropout=True):
    """sample_futures from the window of `episode` that begins at step `start`: (samples (S, P, A,
    4), truth (P, A, 4), graph). The first predicted step is start + W."""
    states = np.asarray(data["states"], dtype=np.float32)
    E, T = states.shape[:2]
    W = model.config.window
    if not 0 <= episode < E:
        raise ValueError(f"--episode {episode}: expected 0 to {E - 1} (the file has {E} episodes)")
    if not (0 <= start and start + W + steps <= T):
        raise ValueError(f"--start {start} and --steps {steps}: a window of {W} and {steps} steps must fit in "
                         f"episodes of {T} steps (start + {W} + steps <= {T})")
    graph = next(g for g, members in sn.graph_groups(data) if episode in members)
    window, future = sn.gather(states, np.array([[episode, start]]), W, steps)
    futures = sample_futures(model, window[0], graph, steps, samples, rng, future[0][:, graph.context],
                             input_noise, dropout)
    return futures, future[0][:, graph.agents], graph


# How good sampled futures are, against draws of the true distribution of futures (the
# simulator's continuations of the same state). Samples (S, ...) and truths (M, ...) share the
# trailing axes; every score is per trailing entry, so it can be read per step and component.

def interval_coverage(samples, truths, level):
    """The share of the truths (M, ...) inside the central `level` interval of the samples
    (S, ...), per entry (...): `level` for a calibrated sampler, less if it is too narrow."""
    low, high = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
    return ((truths >= low) & (truths <= high)).mean(axis=0)


def crps(samples, truths):
    """The continuous ranked probability score of the samples' distribution (S, ...) at the truths
    (M, ...), averaged over them, per entry: E|X - y| - E|X - X'| / 2 (lower is better; for a
    point forecast it is the mean absolute error). E|X - X'| from the sorted samples,
    2 / S^2 sum_i (2i - S - 1) x_(i), in O(S log S) rather than S^2."""
    S = len(samples)
    to_truth = np.abs(samples[:, None] - truths[None]).mean(axis=(0, 1))          # (...)
    ranks = (2 * np.arange(1, S + 1) - S - 1).reshape((S,) + (1,) * (samples.ndim - 1))
    spread = 2.0 / (S * S) * (ranks * np.sort(samples, axis=0)).sum(axis=0)
    return to_truth - spread / 2


def energy_score(samples, truths):
    """The energy score of sampled positions (S, ..., 2) at true ones (M, ..., 2): E||X - y|| -
    E||X - X'|| / 2, the CRPS of a point in the plane, per entry (...)."""
    norm = lambda d: np.sqrt((d * d).sum(axis=-1))
    to_truth = norm(samples[:, None] - truths[None]).mean(axis=(0, 1))
    spread = norm(samples[:, None] - samples[None]).mean(axis=(0, 1))
    return to_truth - spread / 2


def wasserstein(samples, truths):
    """The 1-Wasserstein distance between two equally many samples (S, ...) and (S, ...) of one
    coordinate, per entry: the mean distance between their sorted values (what
    scipy.stats.wasserstein_distance gives for equal counts, without a loop over the entries)."""
    if len(samples) != len(truths):
        raise ValueError(f"wasserstein: expected as many samples as truths, not {len(samples)} and {len(truths)}")
    return np.abs(np.sort(samples, axis=0) - np.sort(truths, axis=0)).mean(axis=0)


# The four samplers `calibrate` compares: (dropout on, input noise on).
SAMPLERS = {"dropout": (True, False), "input noise": (False, True), "both": (True, True),
            "deterministic": (False, False)}


def calibration(model, data, episodes, windows=50, samples=100, steps=40, input_noise=1.0, seed=0, at=30,
                log=print):
    """SwarmNet+'s futures against the simulator's: for `windows` random windows of `episodes`
    (seeded), `samples` futures of `steps` steps from each sampler (SAMPLERS; the deterministic
    model as a point) and as many continuations of the file's own noisy simulator from the same
    state (sims.continuations, the truth). Returns {sampler: {"coverage50", "coverage90" (P, 4),
    "crps" (P, 4), "energy" (P,), "wasserstein" (2,) at step `at` (or the last, if sooner)}},
    each averaged over the windows, agents and truths; steps 1, ..., P."""
    T, W = np.shape(data["states"])[1], model.config.window
    if T < W + steps:
        raise ValueError(f"--steps {steps}: a window of {W} and {steps} steps must fit in episodes of {T} steps")
    at = min(at, steps)
    rng = np.random.default_rng(seed)
    chosen = np.stack([rng.choice(np.asarray(episodes), windows), rng.integers(0, T - W - steps + 1, windows)], 1)
    scores = {name: {"coverage50": 0.0, "coverage90": 0.0, "crps": 0.0, "energy": 0.0, "wasserstein": 0.0}
              for name in SAMPLERS}
    started = time.perf_counter()
    for i, (episode, start) in enumerate(chosen):
        truths = sims.continuations(data, int(episode), int(start + W - 1), steps, samples, seed=seed + 1 + i)
        graph = next(g for g, members in sn.graph_groups(data) if episode in members)
        truths = truths[:, :, graph.agents].astype(np.float64)     # (M, P, A, 4)
        for name, (dropout, noisy) in SAMPLERS.items():
            futures, _, _ = sample_episode(model, data, int(episode), int(start), steps, samples, rng,
                                           input_noise if noisy else 0.0, dropout)
            futures = futures.astype(np.float64)                  # (S, P, A, 4)
            score = scores[name]
            score["coverage50"] += interval_coverage(futures, truths, 0.5).mean(axis=1) / windows   # (P, 4)
            score["coverage90"] += interval_coverage(futures, truths, 0.9).mean(axis=1) / windows
            score["crps"] += crps(futures, truths).mean(axis=1) / windows
            score["energy"] += energy_score(futures[..., :2], truths[..., :2]).mean(axis=1) / windows   # (P,)
            score["wasserstein"] += wasserstein(futures[:, at - 1, :, :2], truths[:, at - 1, :, :2]).mean(0) / windows
        if (i + 1) % 10 == 0 or i + 1 == windows:
            elapsed = time.perf_counter() - started
            log(f"  {i + 1}/{windows} windows, {sn.clock(elapsed)} elapsed, ~{sn.clock(elapsed / (i + 1) * (windows - i - 1))} left")
    return scores


def format_calibration(scores, at=30):
    """calibration() as text: a row per sampler, averaged over steps, and coverage by step."""
    P = len(next(iter(scores.values()))["coverage50"])
    at = min(at, P)
    lines = ["sampler        cover 50%  cover 90%   CRPS x     y      vx     vy    energy  "
             f"W1 x, y at step {at}"]
    for name, s in scores.items():
        crps_by_component = "".join(f"{c:7.3f}" for c in s["crps"].mean(axis=0))        # x, y, vx, vy
        lines.append(f"{name:14s} {s['coverage50'].mean():9.3f} {s['coverage90'].mean():9.3f}  {crps_by_component}  "
                     f"{s['energy'].mean():7.3f}  {s['wasserstein'][0]:6.3f} {s['wasserstein'][1]:6.3f}")
    marks = [p for p in (1, 5, 10, 20, 40) if p <= P]
    lines.append("coverage of the 90% interval (positions) at step " + ", ".join(map(str, marks)) + ":")
    for name, s in scores.items():
        lines.append(f"  {name:14s}" + "".join(f"{s['coverage90'][p - 1, :2].mean():8.3f}" for p in marks))
    lines.append("coverage: the share of the simulator's futures inside the sampler's central interval (a "
                 "calibrated sampler's is the level); CRPS, energy score, W1: lower is better, arena units")
    return "\n".join(lines)
