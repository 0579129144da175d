"""Tests for sims.py's authors' variant (`--variant authors`): the rules of the authors' 2019 code
(siyuzhou/Swarms @261d914, shared/design.md §3), bugs included.

The Boids statistics are checked against reference figures measured on 2,000 episodes of the
authors' own simulator (issue 8): shares and means over 1,000 of ours, with tolerances of a few
standard errors; never sample maxima, which depend on a few episodes. What these 1,000 episodes
gave when the tests were written (seed 0) is noted beside each bound.
"""
import dataclasses

import numpy as np
import pytest

import episodes as ep
import sims

SEED = 0
EPISODES = 1000


def agent_states(data):
    """(E, T, A, 4) float64 states of the agents only."""
    return data["states"][:, :, data["node_kind"] == ep.AGENT].astype(np.float64)


@pytest.fixture(scope="module")
def authors_boids():
    return sims.simulate("boids", EPISODES, seed=SEED, variant="authors")


@pytest.fixture(scope="module")
def our_boids():
    return sims.simulate("boids", EPISODES, seed=SEED)


def obstacle_distances(data):
    """(E, T, A) distance of every agent to the obstacle's centre (one obstacle)."""
    centre = data["states"][:, 0, data["node_kind"] == ep.OBSTACLE, :2].astype(np.float64)   # (E, 1, 2)
    return np.linalg.norm(agent_states(data)[..., :2] - centre[:, None], axis=-1)


# ---- the Boids statistics against the authors' simulator -----------------------------------------

def test_acceleration_is_not_limited(authors_boids):
    # Reference: 8.4% of agent-steps have |dv|/dt above 5, 99th percentile 16.
    v = agent_states(authors_boids)[..., 2:]
    acc = np.linalg.norm(np.diff(v, axis=1), axis=-1) / float(authors_boids["dt"])
    assert 0.070 < (acc > 5).mean() < 0.100          # 0.085 here
    assert 13 < np.percentile(acc, 99) < 19          # 16.0 here


def test_agents_pass_through_the_obstacle(authors_boids):
    # Reference: 4.1% of agent-steps and 79% of episodes have an agent inside the obstacle.
    inside = obstacle_distances(authors_boids) < authors_boids["meta"]["params"]["obstacle_radius"]
    assert 0.033 < inside.mean() < 0.050             # 0.043 here
    assert 0.74 < inside.any(axis=(1, 2)).mean() < 0.84   # 0.797 here


def test_speeds(authors_boids):
    # Reference: mean speed 5.06, 24% of agent-steps at the cap of 10.
    speed = np.linalg.norm(agent_states(authors_boids)[..., 2:], axis=-1)
    assert 4.9 < speed.mean() < 5.3                  # 5.10 here
    assert 0.21 < (speed > 10 * (1 - 1e-5)).mean() < 0.27   # 0.240 here
    assert speed.max() <= 10 * (1 + 1e-5)            # the speed limit they did apply


def test_agents_reach_the_goal(authors_boids):
    # Reference: mean distance to the goal 65.5 at the first recorded step, 3.05 at the last.
    goal = authors_boids["states"][:, 0, authors_boids["node_kind"] == ep.GOAL, :2].astype(np.float64)
    distance = np.linalg.norm(agent_states(authors_boids)[..., :2] - goal[:, None], axis=-1).mean(axis=(0, 2))
    assert 62 < distance[0] < 69                     # 66.0 here
    assert 2.7 < distance[-1] < 3.4                  # 3.06 here


def test_copying_the_last_state_scores_as_on_their_data(authors_boids):
    # Reference: copy-last-state 40-step normalised MSE 273 in our convention (392 on our data):
    # agents only, divided by the agents' mean squared one-step change over whole episodes.
    states = agent_states(authors_boids)
    skip = (np.diff(states, axis=1) ** 2).mean()
    W, P, T = 7, 40, states.shape[1]
    errors = [((states[:, k + W:k + W + P] - states[:, k + W - 1, None]) ** 2).mean() for k in range(T - W - P + 1)]
    assert 255 < np.mean(errors) / skip < 295        # 274 here


def test_our_variant_still_never_enters_an_obstacle(our_boids, authors_boids):
    radius = our_boids["meta"]["params"]["obstacle_radius"]
    assert obstacle_distances(our_boids).min() > radius - 1e-3
    assert obstacle_distances(authors_boids).min() < radius - 4    # the authors' go deep inside


def test_meta_says_which_variant_made_the_file(our_boids, authors_boids):
    assert our_boids["meta"]["variant"] == "ours" and authors_boids["meta"]["variant"] == "authors"
    assert authors_boids["meta"]["params"] == dataclasses.asdict(sims.AuthorsBoidsParams())
    assert authors_boids["meta"]["params"]["max_acceleration"] == float("inf")
    assert "obstacle_contacts" not in authors_boids["meta"]      # nothing is made solid


def test_the_first_recorded_state_is_one_update_after_the_start():
    p = sims.AuthorsBoidsParams()
    data = sims.simulate("boids", 8, seed=3, variant="authors")
    init = sims._initial_conditions("boids", p, 5, 1, 3, 0, 8, "authors")
    acc = sims.authors_boids_acceleration(init["pos"], init["vel"], init["goal"], init["obstacles"], p)
    pos, vel = sims.integrate(init["pos"], init["vel"], acc, 0.3, p.max_speed, p.max_acceleration)
    recorded = agent_states(data)[:, 0]
    np.testing.assert_allclose(recorded[..., :2], pos, atol=1e-4)
    np.testing.assert_allclose(recorded[..., 2:], vel, atol=1e-5)
    assert np.abs(recorded[..., :2] - init["pos"]).max() > 0.1    # not the start itself


# ---- the rules on their own -----------------------------------------------------------------------

def test_boids_avoidance_turns_an_agent_heading_for_the_obstacle_and_ignores_one_moving_away():
    p = sims.AuthorsBoidsParams()
    obstacle = np.array([[[0.0, 0.0]]])
    # Heading along +x towards an obstacle just off its line (ray passes 1 unit from the centre).
    pos, vel = np.array([[[-20.0, 1.0], [20.0, 1.0]]]), np.array([[[5.0, 0.0], [5.0, 0.5]]])
    turn = sims.authors_obstacle_avoidance(pos, vel, obstacle, p)
    # normal_distance = (12 + 8) * sin - 8 < 3: turn away from the centre's side (+y), by
    # (size - nd)^2 / max(dist, size).
    sin = 1 / np.hypot(20, 1)
    nd = (np.hypot(20, 1) - 8 + 8) * sin - 8
    assert turn[0, 0, 1] > 0
    np.testing.assert_allclose(np.linalg.norm(turn[0, 0]), (3 - nd) ** 2 / (np.hypot(20, 1) - 8), rtol=1e-9)
    assert (turn[0, 1] == 0).all()                   # moving away: the obstacle is behind it


def test_boids_avoidance_sees_the_walls():
    p = sims.AuthorsBoidsParams()
    no_obstacles = np.zeros((1, 0, 2))
    # 2 units from the right wall, moving into it at an angle: steered back into the arena.
    towards = sims.authors_obstacle_avoidance(np.array([[[98.0, 0.0]]]), np.array([[[3.0, 1.0]]]), no_obstacles, p)
    assert towards[0, 0, 0] < 0
    # The same place, moving along the wall's normal inwards: nothing in front, no turn.
    away = sims.authors_obstacle_avoidance(np.array([[[98.0, 0.0]]]), np.array([[[-3.0, 1.0]]]), no_obstacles, p)
    assert (away == 0).all()


def test_social_walls_are_measured_to_their_anchor_points():
    p = sims.AuthorsSocialParams()
    no_obstacles = np.zeros((1, 0, 2))
    # Both agents stand 3 units from the right wall's plane, still, at their goal: only the
    # walls act. At the anchor (100, 0) the right wall pushes with A exp(0) = 1; 60 units up the
    # same wall, its anchor is 60 away and the push is A exp((3 - 60) / B), nothing.
    for y, push in ((0.0, 1.0), (60.0, np.exp((3 - np.hypot(3, 60)) / 2))):
        pos = np.array([[[97.0, y]]])
        acc = sims.authors_social_acceleration(pos, np.zeros((1, 1, 2)), pos[:, 0], no_obstacles, p)
        np.testing.assert_allclose(-acc[0, 0, 0], push - np.exp((3 - np.hypot(197, y)) / 2), rtol=1e-9, atol=1e-12)


def test_social_contact_adds_body_force_and_friction():
    p = sims.AuthorsSocialParams()
    no_obstacles = np.zeros((1, 0, 2))
    # Two agents 4 apart (radii sum 6), the second sliding past at speed 1 along y.
    pos = np.array([[[0.0, 0.0], [4.0, 0.0]]])
    vel = np.array([[[0.0, 0.0], [0.0, 1.0]]])
    acc = sims.authors_social_acceleration(pos, vel, np.array([[0.0, 0.0]]), no_obstacles,
                                           dataclasses.replace(p, wall=1e6, goal_seeking=0.0))
    overlap = 2.0
    np.testing.assert_allclose(acc[0, 0], [-(np.exp(overlap / 2) + 2 * overlap), 1 * overlap * 1.0], rtol=1e-9)


def test_authors_chaser_draws_targets_at_random():
    data = sims.simulate("chaser", 400, seed=SEED, variant="authors")
    chase = data["chase_graph"]                                  # [e, target, chaser]
    assert not np.diagonal(chase, axis1=1, axis2=2).any()
    assert (chase.sum(axis=1) == 1).all()                        # each chases one
    unchased = (chase.sum(axis=2) == 0).mean()                   # in a ring, never; here ~1/3
    assert 0.25 < unchased < 0.40                                # 0.32 here
    ours = sims.simulate("chaser", 400, seed=SEED)["chase_graph"]
    assert (ours.sum(axis=2) == 1).all()


# ---- arguments and the command line ---------------------------------------------------------------

def test_a_variant_needs_its_own_parameter_class():
    with pytest.raises(ValueError, match="AuthorsBoidsParams"):
        sims.simulate("boids", 10**8, variant="authors", params=sims.BoidsParams())
    with pytest.raises(ValueError, match="variant 'theirs'"):
        sims.simulate("boids", 10**8, variant="theirs")
    # Our Boids keep a finite acceleration limit: inf is only the authors' (unapplied) default.
    with pytest.raises(ValueError, match="max_acceleration"):
        sims.simulate("boids", 10**8, params=dataclasses.replace(sims.BoidsParams(), max_acceleration=float("inf")))


def test_cli_variant_and_its_parameters(tmp_path, capsys):
    path = tmp_path / "social.npz"
    assert sims.main(["social", "--variant", "authors", "--episodes", "20", "--set", "repulsion=3",
                      "--out", str(path)]) == 0
    assert "authors variant" in capsys.readouterr().out
    data = ep.load(path)
    assert data["meta"]["variant"] == "authors" and data["meta"]["params"]["repulsion"] == 3.0
    assert data["meta"]["substeps"] == 1
    np.testing.assert_array_equal(
        data["states"], sims.simulate("social", 20, variant="authors",
                                      params=dataclasses.replace(sims.AuthorsSocialParams(), repulsion=3.0))["states"])


def test_stats_command_describes_both_variants(authors_boids, our_boids, tmp_path, capsys):
    theirs, ours = sims.describe(authors_boids), sims.describe(our_boids)
    inside = obstacle_distances(authors_boids) < 8 - 1e-3
    assert theirs["share of agent-steps inside an obstacle"] == pytest.approx(inside.mean())
    assert ours["share of agent-steps inside an obstacle"] == 0
    assert ours["share of agent-steps with |dv|/dt above 5"] < 1e-3 < theirs["share of agent-steps with |dv|/dt above 5"]
    path = tmp_path / "authors.npz"
    ep.save(path, authors_boids)
    assert sims.main(["stats", str(path)]) == 0
    out = capsys.readouterr().out
    assert "authors variant" in out and "inside an obstacle" in out
