"""The notebooks' exercises and their checkers.

Each exercise is a function the student writes in a notebook (`my_dense_backward`, ...). Its
checker runs it on fresh random inputs and compares it with an independent truth: central
differences for a gradient, the formula by hand for a value, the module's own function where the
answer is a structure. A checker never raises: it returns a Verdict whose text says what is right,
what is wrong and what was expected, or "not written yet" for a stub, so a notebook left with its
stubs shows no error output.
"""
import dataclasses

import numpy as np
from scipy.stats import wasserstein_distance

import episodes as ep
import gradcheck
import robots
import sampling
import sims
import swarmnet as sn

GOOD = 1e-6          # a right backward's relative error is far below it; a wrong one is far above


@dataclasses.dataclass(frozen=True)
class Verdict:
    passed: bool
    written: bool
    message: str

    def __repr__(self):                    # what a notebook cell shows
        return self.message


def not_written():
    return Verdict(False, False, "not written yet: replace the `raise NotImplementedError` with your code")


def attempt(function, *args):
    """(the student's answer, None) or (None, the Verdict that explains why there is none)."""
    try:
        answer = function(*args)
    except NotImplementedError:
        return None, not_written()
    except Exception as error:             # a student's bug is a message, never a traceback
        return None, Verdict(False, True, f"your function raised {type(error).__name__}: {error}")
    if answer is None:
        return None, not_written()
    return answer, None


def compare(names, answers, truths):
    """One Verdict for arrays compared by shape, then by relative error against their truths."""
    if not isinstance(answers, (tuple, list)) or len(answers) != len(names):
        return Verdict(False, True, f"return {len(names)} arrays, ({', '.join(names)}); got {type(answers).__name__}")
    for name, answer, truth in zip(names, answers, truths):
        if np.shape(answer) != truth.shape:
            return Verdict(False, True, f"{name} has shape {np.shape(answer)}, expected {truth.shape}")
    errors = {name: gradcheck.relative_error(a, t) for name, a, t in zip(names, answers, truths)}
    wrong = [f"{name} is off by a relative error of {e:.2g}" for name, e in errors.items() if not e < GOOD]
    if wrong:
        more = f"; and {len(wrong) - 3} more" if len(wrong) > 3 else ""
        return Verdict(False, True, "; ".join(wrong[:3]) + more + f" (a right answer is below {GOOD:g})")
    listed = ", ".join(names) if len(names) <= 3 else f"all {len(names)} gradients"
    verb = "matches" if len(names) == 1 else "match"
    return Verdict(True, True, f"correct: {listed} {verb} the truth to a relative error of {max(errors.values()):.1e}")


def numerical_gradients(loss, arrays):
    return [gradcheck.numerical_gradient(loss, x) for x in arrays]


# ---- Notebook 2: the layers' backwards -----------------------------------------------------------

def check_dense_backward(my_dense_backward, seed=0):
    """my_dense_backward(dout, x, W) -> (dx, dW, db) for out = x W + b, x (M, C_in)."""
    rng = np.random.default_rng(seed)
    x, W, b = rng.standard_normal((5, 3)), rng.standard_normal((3, 4)), rng.standard_normal(4)
    dout = rng.standard_normal((5, 4))
    answers, verdict = attempt(my_dense_backward, dout, x.copy(), W.copy())
    if verdict:
        return verdict
    loss = lambda: np.sum(sn.dense_forward(x, W, b)[0] * dout)
    return compare(("dx", "dW", "db"), answers, numerical_gradients(loss, (x, W, b)))


def check_conv_time_backward(my_conv_time_backward, seed=0):
    """my_conv_time_backward(dout, x, W) -> (dx, dW, db) for out[m, t] = sum_k x[m, t+k] W[k] + b."""
    rng = np.random.default_rng(seed)
    x, W, b = rng.standard_normal((3, 6, 2)), rng.standard_normal((3, 2, 4)), rng.standard_normal(4)
    dout = rng.standard_normal((3, 4, 4))
    answers, verdict = attempt(my_conv_time_backward, dout, x.copy(), W.copy())
    if verdict:
        return verdict
    loss = lambda: np.sum(sn.conv_time_forward(x, W, b)[0] * dout)
    return compare(("dx", "dW", "db"), answers, numerical_gradients(loss, (x, W, b)))


# ---- Notebook 3: the graph ----------------------------------------------------------------------

def check_agent_edges(my_agent_edges):
    """my_agent_edges(node_kind) -> (sources, destinations) of every agent -> agent edge: sources as
    node indices, destinations as positions among the agents (the order of the edges is free)."""
    node_kind = np.array([ep.AGENT, ep.GOAL, ep.AGENT, ep.OBSTACLE, ep.AGENT, ep.AGENT])
    answers, verdict = attempt(my_agent_edges, node_kind.copy())
    if verdict:
        return verdict
    graph = sn.Graph.build(node_kind, ep.edge_types(node_kind))
    t = ep.AGENT_EDGE
    try:
        pairs = sorted(zip(np.asarray(answers[0]).tolist(), np.asarray(answers[1]).tolist()))
    except (TypeError, IndexError, ValueError):
        return Verdict(False, True, "return two sequences of the same length, (sources, destinations)")
    truth = sorted(zip(graph.src[t].tolist(), graph.dst[t].tolist()))
    if pairs == truth:
        return Verdict(True, True, f"correct: the {len(truth)} agent -> agent edges of {node_kind.tolist()}")
    missing, extra = sorted(set(truth) - set(pairs)), sorted(set(pairs) - set(truth))
    return Verdict(False, True, f"for node kinds {node_kind.tolist()} (agents at nodes "
                   f"{graph.agents.tolist()}): missing (source, destination) {missing[:4]}, not edges {extra[:4]}")


def check_mean_gather_backward(my_mean_gather_backward, seed=0):
    """my_mean_gather_backward(d_gathered, destinations, agents) -> d_messages (B, E, H), for
    gathered[b, a] = the mean of messages[b, e] over the edges e whose destination is agent a."""
    rng = np.random.default_rng(seed)
    node_kind = np.array([ep.AGENT] * 4)
    edge_type = np.where(rng.random((4, 4)) < 0.6, ep.AGENT_EDGE, ep.NO_EDGE)   # agents of unequal in-degree
    np.fill_diagonal(edge_type, ep.NO_EDGE)
    edge_type[0, 1] = edge_type[2, 1] = edge_type[3, 1] = ep.AGENT_EDGE
    graph = sn.Graph.build(node_kind, edge_type, dtype=np.float64)
    t = ep.AGENT_EDGE
    messages = rng.standard_normal((2, len(graph.src[t]), 3))
    d_gathered = rng.standard_normal((2, 4, 3))
    answer, verdict = attempt(my_mean_gather_backward, d_gathered.copy(), graph.dst[t].copy(), 4)
    if verdict:
        return verdict
    loss = lambda: np.sum(graph.into_destinations(messages, t, "mean") * d_gathered)
    return compare(("d_messages",), (answer,), numerical_gradients(loss, (messages,)))


# ---- Notebook 4: the loss and backpropagation through time ----------------------------------------

def check_normalised_mse(my_normalised_mse, seed=0):
    """my_normalised_mse(predictions, targets, b) -> the mean squared error divided by b (a float)."""
    rng = np.random.default_rng(seed)
    predictions, targets = rng.standard_normal((2, 3, 2, 5, 4))
    b = 0.7
    answer, verdict = attempt(my_normalised_mse, predictions.copy(), targets.copy(), b)
    if verdict:
        return verdict
    B, P, A, D = predictions.shape
    truth = sum((predictions[i, s, a, c] - targets[i, s, a, c]) ** 2
                for i in range(B) for s in range(P) for a in range(A) for c in range(D)) / (B * P * A * D) / b
    if np.ndim(answer) != 0:
        return Verdict(False, True, f"return one number, got an array of shape {np.shape(answer)}")
    if not abs(float(answer) - truth) <= 1e-12 * truth:
        return Verdict(False, True, f"got {float(answer):.6f}, expected {truth:.6f} on {B} windows of {P} steps "
                       f"of {A} agents")
    return Verdict(True, True, f"correct: {truth:.6f}")


def two_step_problem(seed):
    """A tiny float64 SwarmNet, a window and the caches of its two-step rollout (the second step's
    window: the first's, moved on one step, its newest agent states the first prediction)."""
    rng = np.random.default_rng(seed)
    config = sn.Config(conv=(2, 2, 2), edge=(3, 3), node=(3,), aggregation="mean")
    params = {k: rng.standard_normal(v.shape) * 0.5 for k, v in sn.init_params(config, rng, np.float64).items()}
    node_kind = np.array([ep.GOAL, ep.OBSTACLE, ep.AGENT, ep.AGENT, ep.AGENT])
    graph = sn.Graph.build(node_kind, ep.edge_types(node_kind), dtype=np.float64)
    scales = sn.Scales(mean=np.zeros(4), std=np.ones(4) * 3, delta=np.ones(4), skip=1.0, dt=0.3)
    window = rng.standard_normal((2, config.window, len(node_kind), 4)) * 3      # (B, W, N, 4)
    context = rng.standard_normal((2, len(graph.context), 4)) * 3               # the next true context

    def rollout():
        first, cache1 = sn.step_forward(window, params, config, graph, scales)  # (B, A, 4)
        newest = np.empty_like(window[:, -1:])
        newest[:, 0, graph.agents], newest[:, 0, graph.context] = first, context
        second, cache2 = sn.step_forward(np.concatenate([window[:, 1:], newest], axis=1), params, config, graph, scales)
        return np.stack([first, second], axis=1), (cache1, cache2)          # (B, 2, A, 4)

    return window, params, graph, rollout


def check_two_step_backward(my_two_step_backward, seed=0):
    """my_two_step_backward(d_predictions, caches, graph) -> (d_window, grads): the gradient of
    sum(d_predictions * predictions) of a two-step rollout with respect to its first window and to
    every weight (a dict by name, summed over both steps)."""
    window, params, graph, rollout = two_step_problem(seed)
    predictions, caches = rollout()
    d_predictions = np.random.default_rng(seed + 1).standard_normal(predictions.shape)
    answers, verdict = attempt(my_two_step_backward, d_predictions.copy(), caches, graph)
    if verdict:
        return verdict
    if not (isinstance(answers, tuple) and len(answers) == 2 and isinstance(answers[1], dict)):
        return Verdict(False, True, "return (d_window, grads) with grads a dict of every weight's gradient")
    d_window, grads = answers
    if sorted(grads) != sorted(params):
        return Verdict(False, True, f"grads has the keys {sorted(grads)}, expected {sorted(params)}")
    loss = lambda: np.sum(rollout()[0] * d_predictions)
    names = ["d_window"] + sorted(params)
    truths = numerical_gradients(loss, [window] + [params[name] for name in sorted(params)])
    return compare(names, [d_window] + [grads[name] for name in sorted(params)], truths)


# ---- Notebook 1: the swarms' rules ---------------------------------------------------------------

def compare_groups(groups, names, answers, truths):
    """compare() over everything, and where it fails, within every group {what it is: an index of the
    arrays} in turn, so that the message names the first group that is wrong."""
    verdict = compare(names, answers, truths)
    if verdict.passed:
        return Verdict(True, True, f"{verdict.message}, on {'; '.join(groups)}")
    shaped = isinstance(answers, (tuple, list)) and len(answers) == len(names) and all(
        np.shape(answer) == truth.shape for answer, truth in zip(answers, truths))
    if not shaped:                         # compare() has said what is wrong with the arrays themselves
        return verdict
    for group, index in groups.items():
        within = compare(names, [np.asarray(a)[index] for a in answers], [t[index] for t in truths])
        if not within.passed:
            return Verdict(False, True, f"for {group}: {within.message}")
    return verdict


def unit_vectors(rng, shape, spread=np.pi, around=None):
    """Unit vectors (*shape, 2) at random angles, within +-spread of the directions `around` (*shape, 2)."""
    angle = rng.uniform(-spread, spread, shape)
    if around is not None:
        angle = angle + np.arctan2(around[..., 1], around[..., 0])
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def check_integrate(my_integrate, seed=0):
    """my_integrate(pos, vel, acc, dt, max_speed, max_acceleration) -> (new_pos, new_vel), each (E, A, 2):
    one semi-implicit Euler step, the acceleration clipped to max_acceleration and the new velocity
    to max_speed (as lengths), the position moved with the new velocity."""
    rng = np.random.default_rng(seed)
    E, dt, max_speed, max_acceleration = 3, 0.3, 10.0, 5.0
    # Agent by agent: within both limits, beyond the acceleration limit, beyond the speed limit, beyond both
    # (an acceleration along the velocity of an agent near full speed takes it past max_speed).
    speed = np.stack([rng.uniform(1, 4, E), rng.uniform(1, 4, E), rng.uniform(9.8, 10, E), rng.uniform(9.8, 10, E)], 1)
    vel = speed[..., None] * unit_vectors(rng, (E, 4))
    asked = np.stack([rng.uniform(0.5, 4, E), rng.uniform(10, 30, E), rng.uniform(3, 4.5, E), rng.uniform(10, 30, E)], 1)
    acc = asked[..., None] * unit_vectors(rng, (E, 4), np.pi / 6, around=vel)
    pos = rng.uniform(-50, 50, (E, 4, 2))
    answers, verdict = attempt(my_integrate, pos.copy(), vel.copy(), acc.copy(), dt, max_speed, max_acceleration)
    if verdict:
        return verdict
    truths = sims.integrate(pos, vel, acc, dt, max_speed, max_acceleration)
    groups = {"the agents within both limits": np.s_[:, 0], "the agents beyond the acceleration limit": np.s_[:, 1],
              "the agents beyond the speed limit": np.s_[:, 2], "the agents beyond both limits": np.s_[:, 3]}
    return compare_groups(groups, ("new_pos", "new_vel"), answers, truths)


def check_separation(my_separation, seed=0):
    """my_separation(pos, size) -> (E, A, 2): Boids' separation of every agent, the sum over the other
    agents j closer than `size` of (x_i - x_j) / d_ij^2. pos (E, A, 2)."""
    rng = np.random.default_rng(seed)
    size, A = 3.0, 5
    pos = np.stack([rng.uniform(-1, 1, (A, 2)),                # every pair closer than size (at most 2.83)
                    np.stack([5.0 * np.arange(A), np.zeros(A)], 1) + rng.uniform(-0.5, 0.5, (A, 2)),  # none
                    rng.uniform(-4, 4, (A, 2))])               # some pairs closer, some farther
    answer, verdict = attempt(my_separation, pos.copy(), size)
    if verdict:
        return verdict
    only = sims.BoidsParams(size=size, cohesion=0, separation=1, alignment=0, obstacle_avoidance=0, goal_seeking=0)
    truth = sims.boids_acceleration(pos, np.zeros_like(pos), np.zeros((3, 2)), np.zeros((3, 0, 2)), only)
    groups = {"the episode whose agents are all closer than size": np.s_[0],
              "the episode whose agents are all farther apart than size": np.s_[1],
              "the episode with pairs both closer and farther than size": np.s_[2]}
    return compare_groups(groups, ("separation",), (answer,), (truth,))


def check_pair_force(my_pair_force, seed=0):
    """my_pair_force(x_i, v_i, x_j, v_j, params) -> (M, 2): the social force per unit mass that agent j
    exerts on agent i, for M pairs (each argument (M, 2); params a sims.SocialParams): repulsion,
    and in contact the body force and the sliding friction."""
    rng = np.random.default_rng(seed)
    p, M = sims.SocialParams(), 6
    x_i = rng.uniform(-10, 10, (M, 2))
    apart = np.concatenate([rng.uniform(3, 5.8, M // 2), rng.uniform(6.5, 14, M - M // 2)])   # 2r = 6
    x_j = x_i + apart[:, None] * unit_vectors(rng, (M,))
    v_i, v_j = rng.uniform(-5, 5, (2, M, 2))
    answer, verdict = attempt(my_pair_force, x_i.copy(), v_i.copy(), x_j.copy(), v_j.copy(), p)
    if verdict:
        return verdict
    # Two agents alone, far from the walls (their force is below 1e-14): the acceleration less the driving term.
    pos, vel, goal = np.stack([x_i, x_j], 1), np.stack([v_i, v_j], 1), rng.uniform(-40, 40, (M, 2))
    acc = sims.social_force_acceleration(pos, vel, goal, np.zeros((M, 0, 2)), p)
    truth = (acc - sims.arrive(pos, vel, goal, p.desired_speed, p.arrive_radius) / p.relaxation_time)[:, 0]
    groups = {"the pairs in contact (d < 2r)": np.s_[:M // 2], "the pairs apart (d > 2r)": np.s_[M // 2:]}
    return compare_groups(groups, ("force",), (answer,), (truth,))



# ---- Notebook 5: SwarmNet+'s intervals -----------------------------------------------------------

# The truths here: a hand computation and sampling.py's coverage, the CRPS over every pair, scipy's W1.


def check_interval_coverage(my_interval_coverage, seed=0):
    """my_interval_coverage(samples, truths, level) -> the share of the truths (M, ...) inside the
    samples' (S, ...) central `level` interval, per entry (...): the interval from np.quantile's
    (1 - level) / 2 and (1 + level) / 2 quantiles over the samples, its ends inside."""
    # By hand: the samples 0, 1, ..., 100 have the central 90% interval [5, 95], which holds
    # 5, 50 and 95 of these six truths.
    samples, truths = np.arange(101.0)[:, None], np.array([[-1.0], [5.0], [50.0], [95.0], [96.0], [100.5]])
    answer, verdict = attempt(my_interval_coverage, samples.copy(), truths.copy(), 0.9)
    if verdict:
        return verdict
    if np.shape(answer) != (1,):
        return Verdict(False, True, f"for samples (101, 1) and truths (6, 1) return one share per entry, shape (1,); "
                       f"got shape {np.shape(answer)}")
    if not abs(float(answer[0]) - 0.5) < 1e-12:
        return Verdict(False, True, f"the samples 0, 1, ..., 100 have the central 90% interval [5, 95], which holds "
                       f"3 of the truths {truths[:, 0].tolist()}: expected 0.5, got {float(answer[0]):.4g}")
    rng = np.random.default_rng(seed)
    samples, truths = rng.standard_normal((50, 3, 2)), rng.standard_normal((40, 3, 2)) * 1.5
    answer, verdict = attempt(my_interval_coverage, samples.copy(), truths.copy(), 0.5)
    if verdict:
        return verdict
    truth = sampling.interval_coverage(samples, truths, 0.5)
    if np.shape(answer) != truth.shape:
        return Verdict(False, True, f"for samples (50, 3, 2) and truths (40, 3, 2) return one share per entry, "
                       f"shape {truth.shape}; got shape {np.shape(answer)}")
    if not np.allclose(answer, truth, rtol=0, atol=1e-12):
        return Verdict(False, True, f"the central 50% interval of 50 samples per entry: expected the shares "
                       f"{truth.ravel().round(3).tolist()}, got {np.ravel(answer).round(3).tolist()}")
    return Verdict(True, True, f"correct: 3 of 6 truths inside [5, 95], and the shares of {truth.size} entries "
                   f"match sampling.interval_coverage")


def pairwise_crps(samples, truths):
    """The CRPS by its definition, E|X - y| - E|X - X'| / 2 over every pair (S^2 terms), per entry."""
    to_truth = np.abs(samples[:, None] - truths[None]).mean(axis=(0, 1))
    spread = np.abs(samples[:, None] - samples[None]).mean(axis=(0, 1))
    return to_truth - spread / 2


def check_crps(my_crps, seed=0):
    """my_crps(samples, truths) -> the CRPS E|X - y| - E|X - X'| / 2 of the samples (S, ...) at the
    truths (M, ...), averaged over the truths, per entry (...)."""
    rng = np.random.default_rng(seed)
    samples, truths = rng.standard_normal((30, 4, 2)), rng.standard_normal((20, 4, 2)) + 0.5
    answer, verdict = attempt(my_crps, samples.copy(), truths.copy())
    if verdict:
        return verdict
    return compare(("crps",), (answer,), (pairwise_crps(samples, truths),))


def check_wasserstein(my_wasserstein, seed=0):
    """my_wasserstein(samples, truths) -> the 1-Wasserstein distance between two equally many
    samples (S, ...) and (S, ...) of one coordinate, per entry (...)."""
    rng = np.random.default_rng(seed)
    samples, truths = rng.standard_normal((25, 3, 2)), rng.standard_normal((25, 3, 2)) * 2 + 1
    answer, verdict = attempt(my_wasserstein, samples.copy(), truths.copy())
    if verdict:
        return verdict
    truth = np.array([wasserstein_distance(samples[:, i, j], truths[:, i, j])
                      for i in range(3) for j in range(2)]).reshape(3, 2)
    return compare(("W1",), (answer,), (truth,))



# ---- Notebook 6: the robot, its controller and W1 by the CDFs ------------------------------------

def unicycle_by_runge_kutta(pose, v, w, h, steps=1000):
    """x' = v cos th, y' = v sin th, th' = w from pose (..., 3) for time h at constant (v, w), by
    classical Runge-Kutta in `steps` steps: the arc's truth, computed without its formula."""
    rate = lambda p: np.stack([v * np.cos(p[..., 2]), v * np.sin(p[..., 2]), w], axis=-1)
    dt = h / steps
    for _ in range(steps):
        k1 = rate(pose)
        k2 = rate(pose + dt / 2 * k1)
        k3 = rate(pose + dt / 2 * k2)
        k4 = rate(pose + dt * k3)
        pose = pose + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return pose


def check_move(my_move, seed=0):
    """my_move(pose, v, w, h) -> the pose (E, A, 3) after driving for time h at constant forward
    speed v and turn rate w (E, A), pose (x, y, th) (E, A, 3); some robots drive straight (w = 0)."""
    rng = np.random.default_rng(seed)
    pose = np.concatenate([rng.uniform(-20, 20, (3, 4, 2)), rng.uniform(-np.pi, np.pi, (3, 4, 1))], axis=-1)
    v, w, h = rng.uniform(-4, 10, (3, 4)), rng.uniform(-5, 5, (3, 4)), 0.3
    w[0, :2] = w[2, 3] = 0.0
    answer, verdict = attempt(my_move, pose.copy(), v.copy(), w.copy(), h)
    if verdict:
        return verdict
    truth = unicycle_by_runge_kutta(pose, v, w, h)
    if np.shape(answer) != truth.shape:
        return Verdict(False, True, f"pose has shape {np.shape(answer)}, expected {truth.shape}")
    straight = w == 0
    if not np.all(np.isfinite(np.asarray(answer, dtype=float)[straight])):
        return Verdict(False, True, "a robot driving straight (w = 0) gets a pose that is not a number: "
                       "the arc's radius v / w is infinite there, its chord is not")
    return compare(("the pose after driving straight", "the pose after turning"),
                   (np.asarray(answer)[straight], np.asarray(answer)[~straight]), (truth[straight], truth[~straight]))


def check_look_ahead_command(my_look_ahead_command, seed=0):
    """my_look_ahead_command(pose, u, robot) -> (v, w), each (E, A): the forward speed and turn rate
    that move the look-ahead point of robots at pose (E, A, 3) at the desired velocity u (E, A, 2)."""
    rng = np.random.default_rng(seed)
    robot = robots.EPuck()
    pose = np.concatenate([rng.uniform(-20, 20, (2, 5, 2)), rng.uniform(-np.pi, np.pi, (2, 5, 1))], axis=-1)
    u = rng.uniform(-4, 4, (2, 5, 2))
    answers, verdict = attempt(my_look_ahead_command, pose.copy(), u.copy(), robot)
    if verdict:
        return verdict
    if not isinstance(answers, (tuple, list)) or len(answers) != 2:
        return Verdict(False, True, f"return 2 arrays, (v, w); got {type(answers).__name__}")
    for name, answer in zip("vw", answers):
        if np.shape(answer) != u.shape[:-1]:
            return Verdict(False, True, f"{name} has shape {np.shape(answer)}, expected {u.shape[:-1]}")
    v, w = (np.asarray(answer, dtype=float) for answer in answers)
    eps = 1e-5                             # the point's velocity under (v, w), by central differences
    point = lambda h: robots.look_ahead_point(robots.move(pose, v, w, h), robot)
    velocity = (point(eps) - point(-eps)) / (2 * eps)
    along = np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)
    across = np.stack([-along[..., 1], along[..., 0]], axis=-1)
    parts = lambda a: ((a * along).sum(-1), (a * across).sum(-1))
    verdict = compare(("the point's velocity along e (set by v)", "the point's velocity across e (set by w)"),
                      parts(velocity), parts(u))
    if verdict.passed:
        return Verdict(True, True, f"correct: every look-ahead point moves at its u, to a relative error of "
                       f"{gradcheck.relative_error(velocity, u):.1e}")
    return verdict


def check_w1_by_cdfs(my_w1_by_cdfs, seed=0):
    """my_w1_by_cdfs(a, b) -> the 1-Wasserstein distance (a float) between the samples a (n,) and
    b (m,), n and m not necessarily equal."""
    rng = np.random.default_rng(seed)
    cases = [(rng.normal(0, 1, 6), rng.normal(0.5, 2, 6)),
             (rng.poisson(3, 5).astype(float), rng.poisson(6, 8).astype(float)),    # counts: ties, other sizes
             (rng.exponential(1, 7), rng.normal(1, 0.2, 3))]
    for a, b in cases:
        answer, verdict = attempt(my_w1_by_cdfs, a.copy(), b.copy())
        if verdict:
            return verdict
        if np.ndim(answer) != 0:
            return Verdict(False, True, f"return one number, got an array of shape {np.shape(answer)}")
        truth = float(wasserstein_distance(a, b))
        if not abs(float(answer) - truth) <= 1e-9 * max(1.0, truth):
            hint = ("" if len(a) == len(b) else
                    "; with samples of different sizes, integrate |F_a - F_b| rather than pair sorted values")
            return Verdict(False, True, f"for samples of {len(a)} and {len(b)} values, {np.round(a, 2).tolist()} and "
                           f"{np.round(b, 2).tolist()}: got {float(answer):.6f}, expected {truth:.6f}{hint}")
    return Verdict(True, True, f"correct: W1 of {len(cases)} pairs of samples, of equal and of different sizes")
