"""The notebooks' exercise checkers: each passes the module's own solution, fails a deliberately
wrong one with a message that says what is wrong, and calls a stub "not written yet" without
raising."""
import dataclasses

import numpy as np
import pytest

import episodes as ep
import robots
import sampling
import sims
import swarmnet as sn
from notebooks import exercises as ex


def stub(*args):
    raise NotImplementedError


def test_a_stub_is_not_written_yet_and_a_crash_is_a_message():
    verdict = ex.check_dense_backward(stub)
    assert not verdict.passed and not verdict.written and "not written yet" in repr(verdict)
    verdict = ex.check_dense_backward(lambda dout, x, W: x[10])
    assert not verdict.passed and verdict.written and "IndexError" in verdict.message
    verdict = ex.check_dense_backward(lambda dout, x, W: (x, W))
    assert not verdict.passed and "return 3 arrays" in verdict.message


# ---- Notebook 2 ------------------------------------------------------------------------------------

def dense_solution(dout, x, W):
    return sn.dense_backward(dout, (x, W))


def conv_solution(dout, x, W):
    return sn.conv_time_backward(dout, sn.conv_time_forward(x, W, np.zeros(W.shape[2]))[1])


def conv_shifted(dout, x, W):
    dx, dW, db = conv_solution(dout, x, W)
    return np.roll(dx, 1, axis=1), dW, db


NOTEBOOK_2 = [
    (ex.check_dense_backward, dense_solution, lambda dout, x, W: (dout @ W.T, x.T @ dout, dout[0]), "db"),
    (ex.check_dense_backward, dense_solution, lambda dout, x, W: ((dout @ W.T).T, x.T @ dout, dout.sum(0)), "dx has shape"),
    (ex.check_conv_time_backward, conv_solution, conv_shifted, "dx is off"),
]


# ---- Notebook 3 ------------------------------------------------------------------------------------

def edges_solution(node_kind):
    graph = sn.Graph.build(node_kind, ep.edge_types(node_kind))
    return graph.src[ep.AGENT_EDGE], graph.dst[ep.AGENT_EDGE]


def edges_as_nodes(node_kind):
    sources, destinations = np.nonzero(ep.edge_types(node_kind) == ep.AGENT_EDGE)
    return sources, destinations                                   # destinations as node indices: wrong


def mean_gather_solution(d_gathered, destinations, agents):
    degree = np.bincount(destinations, minlength=agents)
    return d_gathered[:, destinations] / degree[destinations][None, :, None]


NOTEBOOK_3 = [
    (ex.check_agent_edges, edges_solution, edges_as_nodes, "missing (source, destination)"),
    (ex.check_mean_gather_backward, mean_gather_solution,
     lambda d_gathered, destinations, agents: d_gathered[:, destinations], "d_messages is off"),
]


# ---- Notebook 4 ------------------------------------------------------------------------------------

def two_step_solution(d_predictions, caches, graph):
    d_second, grads_second = sn.step_backward(d_predictions[:, 1], caches[1])
    d_window, grads = sn.step_backward(d_predictions[:, 0] + d_second[:, -1, graph.agents], caches[0])
    d_window[:, 1:] += d_second[:, :-1]
    return d_window, {name: grads[name] + grads_second[name] for name in grads}


def two_step_truncated(d_predictions, caches, graph):
    d_second, grads_second = sn.step_backward(d_predictions[:, 1], caches[1])
    d_window, grads = sn.step_backward(d_predictions[:, 0], caches[0])   # the feedback forgotten
    d_window[:, 1:] += d_second[:, :-1]
    return d_window, {name: grads[name] + grads_second[name] for name in grads}


NOTEBOOK_4 = [
    (ex.check_normalised_mse, lambda p, t, b: sn.mse_forward(p, t, b)[0],
     lambda p, t, b: float(np.mean((p - t) ** 2)), "expected"),
    (ex.check_two_step_backward, two_step_solution, two_step_truncated, "is off by a relative error"),
]


# ---- Notebook 1 ------------------------------------------------------------------------------------



def explicit_euler(pos, vel, acc, dt, max_speed, max_acceleration):
    new_pos, new_vel = sims.integrate(pos, vel, acc, dt, max_speed, max_acceleration)
    return pos + vel * dt, new_vel                                 # moved with the old velocity: wrong


def no_speed_limit(pos, vel, acc, dt, max_speed, max_acceleration):
    return sims.integrate(pos, vel, acc, dt, np.inf, max_acceleration)


def separation_solution(pos, size):
    only = sims.BoidsParams(size=size, cohesion=0, separation=1, alignment=0, obstacle_avoidance=0, goal_seeking=0)
    return sims.boids_acceleration(pos, np.zeros_like(pos), np.zeros((len(pos), 2)), np.zeros((len(pos), 0, 2)), only)


def separation_of_everyone(pos, size):
    return separation_solution(pos, np.inf)                        # no cut-off at size: wrong


def pair_force_solution(x_i, v_i, x_j, v_j, p):
    pos, vel, goal = np.stack([x_i, x_j], 1), np.stack([v_i, v_j], 1), np.zeros((len(x_i), 2))
    acc = sims.social_force_acceleration(pos, vel, goal, np.zeros((len(x_i), 0, 2)), p)
    return (acc - sims.arrive(pos, vel, goal, p.desired_speed, p.arrive_radius) / p.relaxation_time)[:, 0]


def pair_force_without_friction(x_i, v_i, x_j, v_j, p):
    return pair_force_solution(x_i, v_i, x_j, v_j, dataclasses.replace(p, friction=0.0))


NOTEBOOK_1 = [
    (ex.check_integrate, sims.integrate, explicit_euler, "within both limits: new_pos is off"),
    (ex.check_integrate, sims.integrate, no_speed_limit, "beyond the speed limit: new_pos is off"),
    (ex.check_separation, separation_solution, separation_of_everyone, "all farther apart than size"),
    (ex.check_pair_force, pair_force_solution, pair_force_without_friction, "in contact (d < 2r): force is off"),
]


# ---- Notebook 5 ------------------------------------------------------------------------------------



def coverage_outside_ends(samples, truths, level):
    low, high = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
    return ((truths > low) & (truths < high)).mean(axis=0)         # the ends left out: wrong


def coverage_tails_for_ends(samples, truths, level):
    low, high = np.quantile(samples, [level / 2, 1 - level / 2], axis=0)   # the level taken for the tails: wrong
    return ((truths >= low) & (truths <= high)).mean(axis=0)


def wasserstein_unsorted(samples, truths):
    return np.abs(samples - truths).mean(axis=0)                   # pairs the draws as they come: wrong


NOTEBOOK_5 = [
    (ex.check_interval_coverage, sampling.interval_coverage, coverage_outside_ends, "expected 0.5, got 0.3333"),
    (ex.check_interval_coverage, sampling.interval_coverage, coverage_tails_for_ends, "expected 0.5, got 0.1667"),
    (ex.check_crps, sampling.crps, lambda samples, truths: np.abs(samples[:, None] - truths[None]).mean(axis=(0, 1)),
     "crps is off by a relative error"),
    (ex.check_wasserstein, sampling.wasserstein, wasserstein_unsorted, "W1 is off by a relative error"),
]


# ---- Notebook 6 ------------------------------------------------------------------------------------

def move_euler(pose, v, w, h):
    """One Euler step: right for a robot driving straight, wrong along an arc."""
    return pose + h * np.stack([v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), w], axis=-1)


def move_by_radius(pose, v, w, h):
    """The arc through its radius v / w: right while turning, not a number when w = 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        th = pose[..., 2]
        return np.stack([pose[..., 0] + v / w * (np.sin(th + w * h) - np.sin(th)),
                         pose[..., 1] - v / w * (np.cos(th + w * h) - np.cos(th)), th + w * h], axis=-1)


def look_ahead_without_d(pose, u, robot):
    v, w = robots.look_ahead_command(pose, u, robot)
    return v, w * robot.look_ahead                                 # forgot to divide by d


def w1_solution(a, b):
    return robots.compare({"speed": a}, {"speed": b})[0][4]


def w1_sorted(a, b):
    """Sorted values paired: right for samples of one size only."""
    n = min(len(a), len(b))
    return float(np.mean(np.abs(np.sort(a)[:n] - np.sort(b)[:n])))


NOTEBOOK_6 = [
    (ex.check_move, robots.move, move_euler, "the pose after turning is off"),
    (ex.check_move, robots.move, move_by_radius, "not a number"),
    (ex.check_look_ahead_command, robots.look_ahead_command, look_ahead_without_d, "across e (set by w) is off"),
    (ex.check_look_ahead_command, robots.look_ahead_command, lambda pose, u, robot: (np.linalg.norm(u, axis=-1),) * 2,
     "along e (set by v) is off"),
    (ex.check_w1_by_cdfs, w1_solution, lambda a, b: abs(a.mean() - b.mean()), "expected"),
    (ex.check_w1_by_cdfs, w1_solution, w1_sorted, "integrate |F_a - F_b|"),
]


CASES = NOTEBOOK_1 + NOTEBOOK_2 + NOTEBOOK_3 + NOTEBOOK_4 + NOTEBOOK_5 + NOTEBOOK_6


@pytest.mark.parametrize("checker, solution, wrong, says", CASES, ids=lambda case: getattr(case, "__name__", ""))
def test_the_checker_passes_the_solution_and_fails_a_wrong_one_with_a_message(checker, solution, wrong, says):
    verdict = checker(solution)
    assert verdict.passed and verdict.message.startswith("correct"), verdict.message
    verdict = checker(wrong)
    assert not verdict.passed and verdict.written and says in verdict.message, verdict.message
    verdict = checker(stub)
    assert not verdict.passed and not verdict.written, verdict.message


def test_every_checker_has_a_case():
    checkers = {name for name in dir(ex) if name.startswith("check_")}
    assert checkers == {case[0].__name__ for case in CASES}
