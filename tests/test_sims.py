"""Tests for sims.py: the physics of the three simulators, reproducibility, the episode file format,
every bad-input error, and the command line.

The physics tests run over 1,000 episodes with the defaults (5 agents, 1 obstacle where the model
has obstacles); each data set is simulated once per module by a fixture and shared. States are
stored as float32, so recorded limits are compared with a small relative tolerance. Every physics
test has something that could fail: a limit, a direction, a distance, or a negative control.
"""
import dataclasses
import filecmp
import io
import math
import os
import time

import numpy as np
import pytest

import episodes as ep
import sims

SEED = 0
EPISODES = 1000
DT = 0.3
FLOAT32_SLACK = 1e-5       # relative: float32 storage of speeds around 10
ACCEL_SLACK = 1e-4         # relative: |dv| / dt from two float32 velocities
ON_SURFACE = 1e-3          # an agent this close to an obstacle surface is in solid contact
TOO_MANY = 10**8           # episodes: an argument check that ran after the work would never return


# ---- helpers ------------------------------------------------------------------------------------

def agent_states(data):
    """(E, T, A, 4) float64 states of the agents only (node order: context first, then agents)."""
    kinds = np.broadcast_to(data["node_kind"], (data["states"].shape[0], data["states"].shape[2]))
    assert (kinds == kinds[0]).all(), "simulators write one node layout for every episode"
    return data["states"][:, :, kinds[0] == ep.AGENT].astype(np.float64)


def context_positions(data, kind):
    """(E, M, 2) positions at the first step of the context nodes of one kind (goal or obstacle)."""
    return data["states"][:, 0, data["node_kind"] == kind, :2].astype(np.float64)


def speeds(data):
    """(E, T, A) recorded agent speeds."""
    return np.linalg.norm(agent_states(data)[..., 2:], axis=-1)


def accelerations(data):
    """(E, T-1, A) recorded |v[t+1] - v[t]| / dt of every agent-step."""
    v = agent_states(data)[..., 2:]
    return np.linalg.norm(np.diff(v, axis=1), axis=-1) / float(data["dt"])


def obstacle_centre_distances(data):
    """(E, T, A, K) distance from every agent to every obstacle centre at every step."""
    pos = agent_states(data)[..., :2]                                       # (E, T, A, 2)
    obstacles = context_positions(data, ep.OBSTACLE)                      # (E, K, 2)
    return np.linalg.norm(pos[:, :, :, None, :] - obstacles[:, None, None, :, :], axis=-1)


def min_pair_distance(data):
    """The smallest distance between two different agents over all episodes and steps."""
    pos = agent_states(data)[..., :2]                                       # (E, T, A, 2)
    dist = np.linalg.norm(pos[:, :, :, None, :] - pos[:, :, None, :, :], axis=-1)
    A = pos.shape[2]
    dist[:, :, np.arange(A), np.arange(A)] = np.inf
    return dist.min()


def assert_same_data(a, b):
    """Bit-identical: the same keys, the same arrays (dtype and bytes) and the same meta."""
    assert sorted(a) == sorted(b)
    for key in a:
        if key == "meta":
            assert a[key] == b[key]
        else:
            x, y = np.asarray(a[key]), np.asarray(b[key])
            assert x.dtype == y.dtype and x.shape == y.shape, key
            assert x.tobytes() == y.tobytes(), key


def files_in(folder):
    return sorted(os.listdir(folder))


# ---- the 1,000-episode data sets, simulated once per module ------------------------------------

@pytest.fixture(scope="module")
def boids():
    return sims.simulate("boids", EPISODES, seed=SEED)


@pytest.fixture(scope="module")
def boids3():
    return sims.simulate("boids", EPISODES, obstacles=3, seed=SEED)


@pytest.fixture(scope="module")
def social():
    return sims.simulate("social", EPISODES, seed=SEED)


@pytest.fixture(scope="module")
def social_without_repulsion():
    """Negative control: no agent repulsion, no body force, no friction (the driving term remains)."""
    params = dataclasses.replace(sims.SocialParams(), repulsion=0.0, body_force=0.0, friction=0.0)
    return sims.simulate("social", EPISODES, seed=SEED, params=params)


@pytest.fixture(scope="module")
def chaser():
    return sims.simulate("chaser", EPISODES, seed=SEED)


@pytest.fixture(scope="module")
def chaser2():
    return sims.simulate("chaser", 300, seed=SEED, params=sims.ChaserParams(targets=2))


ALL_MODELS = ["boids", "social", "chaser"]


@pytest.fixture
def dataset(request):
    """The 1,000-episode data set of the model named by the test's parameter."""
    return request.getfixturevalue(request.param)


# ==== 1. Physics =================================================================================

@pytest.mark.parametrize("dataset", ALL_MODELS, indirect=True)
def test_no_recorded_speed_above_max_speed_and_all_finite(dataset):
    p = sims.MODELS[dataset["meta"]["simulator"]]()
    assert np.isfinite(dataset["states"]).all()
    assert speeds(dataset).max() <= p.max_speed * (1 + FLOAT32_SLACK)


def test_boids_acceleration_limit_except_in_solid_obstacle_contact(boids):
    p = sims.BoidsParams()
    # The solid-obstacle contact removes inward velocity, which is not an acceleration of the rule:
    # leave out the agent-steps that end on an obstacle surface.
    ends_on_surface = obstacle_centre_distances(boids)[:, 1:].min(-1) < p.obstacle_radius + ON_SURFACE
    assert ends_on_surface.mean() < 1e-3, "contacts must be rare, or the test excludes too much"
    assert accelerations(boids)[~ends_on_surface].max() <= p.max_acceleration * (1 + ACCEL_SLACK)


def test_chaser_acceleration_limit(chaser):
    assert accelerations(chaser).max() <= 10.0 * (1 + ACCEL_SLACK)


def test_social_acceleration_limit_over_the_recorded_step(social):
    # Sub-steps each stay below max_acceleration, so their sum over one recorded dt does too.
    # (With the defaults the limit of 40 is not reached: measured ~26.7.)
    assert accelerations(social).max() <= sims.SocialParams().max_acceleration * (1 + ACCEL_SLACK)


def test_social_acceleration_limit_when_it_binds():
    # A limit of 15, below what the forces ask for: the clip must hold, and must actually act.
    p = dataclasses.replace(sims.SocialParams(), max_acceleration=15.0)
    acc = accelerations(sims.simulate("social", 200, seed=SEED, params=p))
    assert 0.99 * 15.0 < acc.max() <= 15.0 * (1 + ACCEL_SLACK)


@pytest.mark.parametrize("dataset", ["boids", "boids3"], indirect=True)
def test_boids_never_enter_an_obstacle(dataset):
    radius = sims.BoidsParams().obstacle_radius
    closest = obstacle_centre_distances(dataset).min()
    assert closest >= radius - 1          # the bound: never more than 1 unit inside
    assert closest >= radius - ON_SURFACE  # what solid obstacles give: at most on the surface (~7.99999)


def test_social_agents_never_enter_an_obstacle(social):
    # Measured ~10.7 with radius 8: the repulsion keeps bodies away from the surface.
    assert obstacle_centre_distances(social).min() >= sims.SocialParams().obstacle_radius - 1


def test_boids_approach_the_goal(boids):
    pos = agent_states(boids)[..., :2]
    goal = context_positions(boids, ep.GOAL)                              # (E, 1, 2)
    to_goal = np.linalg.norm(pos - goal[:, None], axis=-1)                  # (E, T, A)
    # Measured ~67 at the start and ~4.8 at the end.
    assert to_goal[:, -1].mean() < 0.25 * to_goal[:, 0].mean()


def test_social_agents_keep_their_distance(social):
    # Bodies of radius 3 touch at 6; measured minimum ~5.8 over all episodes and steps.
    assert min_pair_distance(social) >= 2 * sims.SocialParams().radius - 1


def test_social_negative_control_without_repulsion_agents_overlap(social_without_repulsion):
    # The same statistic without the interaction terms: it must fall far below (measured ~2e-4),
    # so the test above would catch a missing repulsion.
    assert min_pair_distance(social_without_repulsion) < sims.SocialParams().radius


def chaser_direction_check(data):
    """For agent-steps whose speed was not clipped: (fraction of such steps, their minimum cosine
    between dv = v[t+1] - v[t] and the sum over the agent's targets of (x_target - x))."""
    states = agent_states(data)
    pos, vel = states[:, :-1, :, :2], states[..., 2:]
    chase = data["chase_graph"].astype(np.float64)                          # [e, target, chaser]
    towards = np.einsum("eji,etjd->etid", chase, pos) - chase.sum(1)[:, None, :, None] * pos
    dv = np.diff(vel, axis=1)
    # Speed clipping bends dv; a speed below the limit at t+1 means it was not clipped.
    unclipped = np.linalg.norm(vel[:, 1:], axis=-1) < sims.ChaserParams().max_speed * (1 - 1e-3)
    cos = (dv * towards).sum(-1) / (np.linalg.norm(dv, axis=-1) * np.linalg.norm(towards, axis=-1))
    return unclipped.mean(), cos[unclipped].min()


@pytest.mark.parametrize("dataset", ["chaser", "chaser2"], indirect=True)
def test_each_chaser_accelerates_towards_its_targets(dataset):
    unclipped_fraction, worst_cosine = chaser_direction_check(dataset)
    assert unclipped_fraction > 0.1       # measured ~0.2 of 245,000 agent-steps with one target
    assert worst_cosine > 0.99            # measured 0.999998


@pytest.mark.parametrize("dataset, targets", [("chaser", 1), ("chaser2", 2)], indirect=["dataset"])
def test_chase_graph_has_no_self_chasing_and_the_right_number_of_targets(dataset, targets):
    chase = dataset["chase_graph"]                                          # [e, target, chaser]
    assert chase.shape == (len(dataset["states"]), 5, 5)
    assert set(np.unique(chase)) <= {0, 1}
    assert not np.diagonal(chase, axis1=1, axis2=2).any()
    assert (chase.sum(axis=1) == targets).all()    # every agent chases `targets` agents
    assert (chase.sum(axis=2) == targets).all()    # the ring: every agent is chased as often


def test_chase_graph_is_a_random_assignment(chaser):
    # Not always the same ring: many different graphs over 1,000 episodes of 5 agents (24 rings).
    assert len({g.tobytes() for g in chaser["chase_graph"]}) == 24


# ---- the rule functions on their own, as controllers ---------------------------------------------

NO_OBSTACLES = np.zeros((1, 0, 2))


def test_boids_rule_lone_agent_heads_for_a_goal_on_its_right():
    acc = sims.boids_acceleration(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.array([[50.0, 0.0]]),
                                  NO_OBSTACLES)
    # Only goal seeking acts: 0.5 * (max_speed * unit vector to the goal - v) = (5, 0).
    np.testing.assert_allclose(acc, [[[5.0, 0.0]]], atol=1e-12)


def separation_only():
    return dataclasses.replace(sims.BoidsParams(), cohesion=0.0, alignment=0.0, goal_seeking=0.0)


def test_boids_rule_separation_pushes_close_agents_apart():
    pos = np.array([[[0.0, 0.0], [1.0, 0.0]]])                  # 1 apart, closer than size 3
    acc = sims.boids_acceleration(pos, np.zeros_like(pos), np.zeros((1, 2)), NO_OBSTACLES,
                                  separation_only())
    # 2 * (x - x_j) / d^2 with d = 1: (-2, 0) for the left agent, (+2, 0) for the right one.
    np.testing.assert_allclose(acc, [[[-2.0, 0.0], [2.0, 0.0]]], atol=1e-12)


def test_boids_rule_no_separation_beyond_size():
    pos = np.array([[[0.0, 0.0], [4.0, 0.0]]])                  # 4 apart, size is 3
    acc = sims.boids_acceleration(pos, np.zeros_like(pos), np.zeros((1, 2)), NO_OBSTACLES,
                                  separation_only())
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_social_force_rule_pushes_overlapping_agents_apart():
    p = dataclasses.replace(sims.SocialParams(), desired_speed=0.0)   # no driving: only the contact
    pos = np.array([[[0.0, 0.0], [4.0, 0.0]]])                  # bodies of radius 3 overlap by 2
    acc = sims.social_force_acceleration(pos, np.zeros_like(pos), np.array([[0.0, 50.0]]),
                                         NO_OBSTACLES, p)
    assert acc[0, 0, 0] < -100 and acc[0, 1, 0] > 100           # A e^(2/B) + k*2 = ~294 apart
    np.testing.assert_allclose(acc[0, 0], -acc[0, 1], atol=1e-9)  # Newton's third law
    np.testing.assert_allclose(acc[0, :, 1], 0.0, atol=1e-9)    # along the line between them


def test_chaser_rule_is_the_sum_of_offsets_to_the_targets():
    rng = np.random.default_rng(SEED)
    pos = rng.uniform(-20, 20, (3, 5, 2))
    chase = (rng.random((3, 5, 5)) < 0.4).astype(np.int8)       # chase[e, target, chaser]
    expected = np.zeros_like(pos)
    for e in range(3):
        for chaser_ in range(5):
            for target in range(5):
                if chase[e, target, chaser_]:
                    expected[e, chaser_] += pos[e, target] - pos[e, chaser_]
    np.testing.assert_allclose(sims.chaser_acceleration(pos, chase), expected, atol=1e-12)


def test_solid_obstacle_puts_an_agent_back_on_its_surface_without_inward_speed():
    pos, vel = np.array([[[5.0, 0.0]]]), np.array([[[-3.0, 2.0]]])  # inside radius 8, moving in
    pos, vel, contacts = sims.keep_out_of_obstacles(pos, vel, np.zeros((1, 1, 2)), 8.0)
    assert contacts == 1
    np.testing.assert_allclose(pos, [[[8.0, 0.0]]])
    np.testing.assert_allclose(vel, [[[0.0, 2.0]]])             # the tangential part stays


def test_edge_types_of_one_layout():
    G, O, A = ep.GOAL, ep.OBSTACLE, ep.AGENT
    expected = np.array([[0, 0, 1, 1],     # goal -> every agent
                         [0, 0, 2, 2],     # obstacle -> every agent
                         [0, 0, 0, 3],     # agent -> the other agent, never itself or context
                         [0, 0, 3, 0]])
    np.testing.assert_array_equal(ep.edge_types([G, O, A, A]), expected)


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("agents", [2, 40])
def test_any_number_of_agents(model, agents):
    data = sims.simulate(model, 3, agents=agents, steps=8, seed=SEED)
    obstacles = 0 if model == "chaser" else 1
    context = [] if model == "chaser" else [ep.GOAL] + [ep.OBSTACLE] * obstacles
    expected_kinds = np.array(context + [ep.AGENT] * agents)
    assert data["states"].shape == (3, 8, len(expected_kinds), 4)
    np.testing.assert_array_equal(data["node_kind"], expected_kinds)
    np.testing.assert_array_equal(data["edge_type"], ep.edge_types(expected_kinds))
    assert np.isfinite(data["states"]).all()
    assert speeds(data).max() <= sims.MODELS[model]().max_speed * (1 + FLOAT32_SLACK)
    ep.validate(data)                   # and the result is a valid episode dict
    # The agents move: velocity changes, and (for the chaser) each agent chases one other agent.
    assert np.abs(np.diff(agent_states(data)[..., 2:], axis=1)).max() > 0
    if model == "chaser":
        assert (data["chase_graph"].sum(axis=1) == 1).all()


# ==== 2. Reproducibility =========================================================================

@pytest.mark.parametrize("model", ALL_MODELS)
def test_same_seed_gives_bit_identical_episodes(model):
    assert_same_data(sims.simulate(model, 20, seed=3), sims.simulate(model, 20, seed=3))


@pytest.mark.parametrize("model", ALL_MODELS)
def test_different_seed_gives_different_episodes(model):
    a, b = sims.simulate(model, 20, seed=3), sims.simulate(model, 20, seed=4)
    assert not np.array_equal(a["states"], b["states"])


@pytest.mark.parametrize("model", ALL_MODELS)
def test_chunk_size_does_not_change_small_runs(model):
    assert_same_data(sims.simulate(model, 30, steps=6, chunk=7), sims.simulate(model, 30, steps=6))


@pytest.fixture(scope="module")
def boids_1100():
    """1,100 boids episodes: more than one random block of 1,024 (few steps, to stay quick)."""
    return sims.simulate("boids", 1100, steps=8, seed=SEED)


def test_chunk_size_does_not_change_episodes_across_a_block_boundary(boids_1100):
    # chunk=7 cuts blocks at odd places, one chunk straddles episode 1,024.
    assert_same_data(sims.simulate("boids", 1100, steps=8, seed=SEED, chunk=7), boids_1100)


def test_episodes_1020_to_1030_are_the_same_whatever_the_chunk(boids_1100):
    for chunk in (1021, 1024, 1025):
        part = sims.simulate("boids", 1031, steps=8, seed=SEED, chunk=chunk)
        np.testing.assert_array_equal(part["states"][1020:1031], boids_1100["states"][1020:1031])


def test_prefix_stability(boids_1100):
    # Episode i of a seed does not depend on how many episodes were asked for.
    first10 = sims.simulate("boids", 10, steps=8, seed=SEED)
    np.testing.assert_array_equal(first10["states"], boids_1100["states"][:10])


def test_two_workers_give_the_same_episodes_as_one():
    # 3,000 episodes: two chunks of the default 2,048, three random blocks of 1,024.
    one = sims.simulate("boids", 3000, steps=5, seed=SEED, workers=1)
    two = sims.simulate("boids", 3000, steps=5, seed=SEED, workers=2)
    assert_same_data(one, two)


def test_cli_same_command_gives_byte_identical_files_with_any_workers(tmp_path):
    command = ["boids", "--episodes", "3000", "--steps", "5", "--seed", "1"]
    for name, extra in (("a.npz", []), ("b.npz", []), ("c.npz", ["--workers", "2"])):
        assert sims.main(command + extra + ["--out", str(tmp_path / name)]) == 0
    assert filecmp.cmp(tmp_path / "a.npz", tmp_path / "b.npz", shallow=False)
    assert filecmp.cmp(tmp_path / "a.npz", tmp_path / "c.npz", shallow=False)


# ==== 3. File round trip =========================================================================

@pytest.mark.parametrize("model", ALL_MODELS)
def test_save_then_load_gives_the_same_data(model, tmp_path):
    data = sims.simulate(model, 20, seed=5)
    ep.save(tmp_path / "d.npz", data)
    loaded = ep.load(tmp_path / "d.npz")
    assert_same_data({**loaded, "dt": np.float64(loaded["dt"])}, data)
    assert loaded["meta"]["simulator"] == model and loaded["meta"]["seed"] == 5
    assert loaded["meta"]["params"] == dataclasses.asdict(sims.MODELS[model]())


def hand_written(E=2, T=3):
    """What a user with a tracker would write: 3 agents after one goal and one obstacle, float64,
    a per-episode node_kind, no meta."""
    kinds = np.array([ep.GOAL, ep.OBSTACLE, ep.AGENT, ep.AGENT, ep.AGENT])
    rng = np.random.default_rng(SEED)
    return {"states": rng.normal(size=(E, T, len(kinds), 4)),
            "node_kind": np.tile(kinds, (E, 1)),
            "edge_type": ep.edge_types(kinds),
            "dt": 0.1}


def test_a_hand_written_file_with_context_loads(tmp_path):
    data = hand_written()
    np.savez(tmp_path / "mine.npz", **data)
    loaded = ep.load(tmp_path / "mine.npz")
    assert loaded["states"].dtype == np.float64           # not converted behind the user's back
    np.testing.assert_array_equal(loaded["states"], data["states"])
    np.testing.assert_array_equal(loaded["node_kind"], data["node_kind"])
    np.testing.assert_array_equal(loaded["edge_type"], data["edge_type"])
    assert loaded["dt"] == 0.1 and loaded["meta"] == {}


def test_a_hand_written_file_with_only_agents_loads(tmp_path):
    kinds = np.zeros(7, dtype=int)
    states = np.random.default_rng(SEED).normal(size=(4, 10, 7, 4)).astype(np.float32)
    np.savez(tmp_path / "agents.npz", states=states, node_kind=kinds, edge_type=ep.edge_types(kinds),
             dt=0.3)
    loaded = ep.load(tmp_path / "agents.npz")
    np.testing.assert_array_equal(loaded["states"], states)
    assert (loaded["edge_type"] == 3 - 3 * np.eye(7)).all()    # every agent -> every other one


# ==== 4. Every bad input =========================================================================

def without(key):
    return lambda d: {k: v for k, v in d.items() if k != key}


def changed(key, make):
    return lambda d: {**d, key: make(d)}


def set_at(key, index, value):
    def change(d):
        array = np.array(d[key])
        array[index] = value
        return {**d, key: array}
    return change


BAD_FILES = {
    "missing states": (without("states"), "states"),
    "missing node_kind": (without("node_kind"), "node_kind"),
    "missing edge_type": (without("edge_type"), "edge_type"),
    "missing dt": (without("dt"), "dt"),
    "states 3-D": (changed("states", lambda d: d["states"][..., 0]), "states"),
    "states last dim 3": (changed("states", lambda d: d["states"][..., :3]), "states"),
    "integer states": (changed("states", lambda d: d["states"].astype(np.int64)), "states"),
    "NaN in states": (set_at("states", (1, 2, 3, 0), np.nan), "states"),
    "inf in states": (set_at("states", (0, 0, 0, 1), np.inf), "states"),
    "node_kind wrong shape": (changed("node_kind", lambda d: d["node_kind"][:, :4]), "node_kind"),
    "node_kind value 5": (set_at("node_kind", (0, 2), 5), "node_kind"),
    "episode without agents": (set_at("node_kind", (1, slice(2, None)), ep.OBSTACLE), "node_kind"),
    "edge_type wrong shape": (changed("edge_type", lambda d: d["edge_type"][:, :4]), "edge_type"),
    "edge_type value 7": (set_at("edge_type", (2, 3), 7), "edge_type"),
    "self-loop": (set_at("edge_type", (2, 2), ep.AGENT_EDGE), "edge_type"),
    "goal edge from an agent": (set_at("edge_type", (2, 3), ep.GOAL_EDGE), "edge_type"),
    "edge into a context node": (set_at("edge_type", (2, 0), ep.AGENT_EDGE), "edge_type"),
    "dt zero": (changed("dt", lambda d: 0.0), "dt"),
    "dt negative": (changed("dt", lambda d: -0.3), "dt"),
    "dt not a scalar": (changed("dt", lambda d: np.array([0.3, 0.3])), "dt"),
    "dt NaN": (changed("dt", lambda d: np.nan), "dt"),
    "meta not JSON": (changed("meta", lambda d: np.array("{simulator: boids")), "meta"),
    "meta JSON but not an object": (changed("meta", lambda d: np.array("[1, 2]")), "meta"),
}


@pytest.mark.parametrize("mutate, key", BAD_FILES.values(), ids=BAD_FILES.keys())
def test_load_rejects_a_bad_file_naming_the_key(mutate, key, tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, **mutate(hand_written()))
    with pytest.raises(ep.DatasetError, match=f"'{key}'"):
        ep.load(path)


def test_the_bad_file_base_is_itself_valid(tmp_path):
    # So every rejection above is due to its one change.
    np.savez(tmp_path / "good.npz", **hand_written())
    ep.load(tmp_path / "good.npz")


def test_load_rejects_a_garbage_file(tmp_path):
    path = tmp_path / "garbage.npz"
    path.write_bytes(b"this is not a zip file\n" * 10)
    with pytest.raises(ep.DatasetError, match="garbage.npz"):
        ep.load(path)


def test_load_rejects_a_bare_npy_array(tmp_path):
    path = tmp_path / "array.npy"
    np.save(path, np.zeros((2, 3, 4, 4)))
    with pytest.raises(ep.DatasetError, match="array.npy"):
        ep.load(path)


def test_load_rejects_a_missing_file(tmp_path):
    with pytest.raises(ep.DatasetError, match="no such file"):
        ep.load(tmp_path / "nothing.npz")


def test_save_rejects_a_wrong_suffix_and_writes_nothing(tmp_path):
    with pytest.raises(ep.DatasetError, match=".npz"):
        ep.save(tmp_path / "d.txt", hand_written())
    assert files_in(tmp_path) == []


BAD_SIMULATE = {
    "negative episodes": (dict(model="boids", episodes=-5), "episodes"),
    "zero episodes": (dict(model="boids", episodes=0), "episodes"),
    "zero steps": (dict(model="boids", episodes=TOO_MANY, steps=0), "steps"),
    "unknown model": (dict(model="flock", episodes=TOO_MANY), "flock"),
    "one agent": (dict(model="social", episodes=TOO_MANY, agents=1), "agents"),
    "inf parameter": (dict(model="boids", episodes=TOO_MANY,
                           params=dataclasses.replace(sims.BoidsParams(), max_speed=math.inf)), "max_speed"),
    "nan parameter": (dict(model="social", episodes=TOO_MANY,
                           params=dataclasses.replace(sims.SocialParams(), repulsion=math.nan)), "repulsion"),
    "wrong params class": (dict(model="social", episodes=TOO_MANY, params=sims.BoidsParams()), "params"),
    "chaser with obstacles": (dict(model="chaser", episodes=TOO_MANY, obstacles=1), "obstacles"),
    "targets = agents": (dict(model="chaser", episodes=TOO_MANY, params=sims.ChaserParams(targets=5)), "targets"),
    "zero dt": (dict(model="boids", episodes=TOO_MANY, dt=0.0), "dt"),
}


@pytest.mark.parametrize("kwargs, name", BAD_SIMULATE.values(), ids=BAD_SIMULATE.keys())
def test_simulate_fails_at_once_on_bad_arguments(kwargs, name):
    # TOO_MANY episodes: a check made after the work would not return in this test's lifetime.
    with pytest.raises(ValueError, match=name):
        sims.simulate(**kwargs)


def run_cli(argv, capsys):
    """sims.main(argv) -> (exit code, stdout, stderr)."""
    code = sims.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


BAD_CLI = {
    "negative episodes": (["boids", "--episodes", "-5"], "episodes"),
    "zero steps": (["boids", "--episodes", TOO_MANY, "--steps", "0"], "steps"),
    "max_speed nan": (["boids", "--episodes", TOO_MANY, "--set", "max_speed=nan"], "max_speed"),
    "max_speed inf": (["social", "--episodes", TOO_MANY, "--set", "max_speed=inf"], "max_speed"),
    "unknown parameter": (["social", "--episodes", TOO_MANY, "--set", "speed=3"], "speed"),
    "parameter not a number": (["boids", "--episodes", TOO_MANY, "--set", "size=big"], "size"),
    "chaser with obstacles": (["chaser", "--episodes", TOO_MANY, "--obstacles", "1"], "obstacles"),
    "targets >= agents": (["chaser", "--episodes", TOO_MANY, "--set", "targets=5"], "targets"),
}


@pytest.mark.parametrize("args, name", BAD_CLI.values(), ids=BAD_CLI.keys())
def test_cli_fails_at_once_on_bad_arguments_and_leaves_no_file(args, name, tmp_path, capsys):
    code, out, err = run_cli(args + ["--out", tmp_path / "d.npz"], capsys)
    assert code == 2
    assert "error" in err and name in err and out == ""
    assert files_in(tmp_path) == []                    # neither the file nor a .partial-* temp file


def test_cli_unknown_model_exits_with_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:           # argparse rejects the sub-command itself
        sims.main(["flock", "--out", str(tmp_path / "d.npz")])
    assert exit_.value.code == 2
    assert "invalid choice: 'flock'" in capsys.readouterr().err
    assert files_in(tmp_path) == []


def test_cli_output_folder_that_does_not_exist(tmp_path, capsys):
    code, _, err = run_cli(["boids", "--episodes", TOO_MANY, "--out", tmp_path / "missing" / "d.npz"], capsys)
    assert code == 2 and "does not exist" in err
    assert files_in(tmp_path) == []


def test_cli_output_folder_that_cannot_be_written(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as root (or similar): a 0o500 folder is still writable, so the "
                        "unwritable-folder error cannot happen here")
        code, _, err = run_cli(["boids", "--episodes", TOO_MANY, "--out", locked / "d.npz"], capsys)
        assert code == 2 and "cannot be written" in err
        assert files_in(locked) == []
    finally:
        locked.chmod(0o700)


def test_cli_wrong_suffix(tmp_path, capsys):
    code, _, err = run_cli(["boids", "--episodes", TOO_MANY, "--out", tmp_path / "d.csv"], capsys)
    assert code == 2 and ".npz" in err
    assert files_in(tmp_path) == []


def failing_savez(file, **arrays):
    """np.savez that fails midway: it writes some bytes, then the disk is 'full'."""
    file.write(b"PK\x03\x04 half a zip file")
    raise OSError("No space left on device (simulated)")


def test_a_failed_save_leaves_the_old_file_and_no_temp_file(tmp_path, monkeypatch):
    path = tmp_path / "d.npz"
    ep.save(path, sims.simulate("chaser", 3, seed=1))
    old = path.read_bytes()
    monkeypatch.setattr(ep.np, "savez", failing_savez)
    with pytest.raises(OSError, match="No space"):
        ep.save(path, sims.simulate("chaser", 3, seed=2))
    assert path.read_bytes() == old
    assert files_in(tmp_path) == ["d.npz"]


def test_a_failed_save_from_the_cli_leaves_no_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(ep.np, "savez", failing_savez)
    code, out, err = run_cli(["chaser", "--episodes", "5", "--out", tmp_path / "d.npz"], capsys)
    assert code == 2 and "No space" in err and out == ""
    assert files_in(tmp_path) == []


# ==== 5. Command line ============================================================================

def test_cli_generates_a_loadable_file_with_a_one_line_summary(tmp_path, capsys):
    path = tmp_path / "boids.npz"
    code, out, _ = run_cli(["boids", "--episodes", "20", "--out", path], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    assert len(lines) == 1 and "20 episodes" in lines[0] and "boids.npz" in lines[0]
    data = ep.load(path)
    assert data["states"].shape == (20, 60, 7, 4)
    assert data["meta"]["simulator"] == "boids" and data["meta"]["seed"] == 0
    # The CLI writes what simulate returns for the same arguments.
    np.testing.assert_array_equal(data["states"], sims.simulate("boids", 20)["states"])


def test_cli_set_changes_a_parameter(tmp_path, capsys):
    path = tmp_path / "slow.npz"
    assert run_cli(["chaser", "--episodes", "20", "--set", "max_speed=3", "--out", path], capsys)[0] == 0
    data = ep.load(path)
    assert data["meta"]["params"]["max_speed"] == 3.0
    assert speeds(data).max() <= 3.0 * (1 + FLOAT32_SLACK)


@pytest.fixture(scope="module")
def short_file(tmp_path_factory):
    """A small boids file of 6 steps, so that its animation is quick."""
    path = tmp_path_factory.mktemp("show") / "short.npz"
    ep.save(path, sims.simulate("boids", 3, steps=6, obstacles=2))
    return path


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".gif", b"GIF8")])
def test_show_writes_a_picture(short_file, suffix, magic, tmp_path, capsys):
    out = tmp_path / f"x{suffix}"
    code, _, _ = run_cli(["show", short_file, "--episode", "2", "--out", out], capsys)
    assert code == 0
    assert out.stat().st_size > 1000 and out.read_bytes().startswith(magic)


@pytest.mark.parametrize("episode", ["3", "-1"])
def test_show_rejects_an_episode_out_of_range(short_file, episode, tmp_path, capsys):
    code, _, err = run_cli(["show", short_file, "--episode", episode, "--out", tmp_path / "x.png"], capsys)
    assert code == 2 and "episode" in err
    assert files_in(tmp_path) == []


def test_show_rejects_a_bad_file(tmp_path, capsys):
    (tmp_path / "bad.npz").write_bytes(b"not an episode file")
    code, _, err = run_cli(["show", tmp_path / "bad.npz", "--out", tmp_path / "x.png"], capsys)
    assert code == 2 and "bad.npz" in err


def check_bench_output(text):
    lines = text.strip().splitlines()
    assert lines[0].split()[0] == "model"
    rows = [line.split() for line in lines[1:]]
    assert [row[0] for row in rows] == ALL_MODELS
    for row in rows:
        assert float(row[-1].replace(",", "")) > 0    # agent-steps per second


def test_bench_prints_a_positive_rate_per_model():
    out = io.StringIO()
    sims.bench(episodes=50, seconds=0.1, out=out)
    check_bench_output(out.getvalue())


def test_cli_bench_prints_to_stdout(monkeypatch, capsys):
    # The CLI's bench with a short time per model (2 s each by default).
    real_bench = sims.bench
    monkeypatch.setattr(sims, "bench", lambda episodes: real_bench(episodes, seconds=0.05))
    code, out, _ = run_cli(["bench", "--episodes", "50"], capsys)
    assert code == 0
    check_bench_output(out)


# ==== 6. Speed (slow: out of the default run) =====================================================

@pytest.mark.slow
def test_fifty_thousand_boids_episodes_under_a_minute(tmp_path, capsys):
    path = tmp_path / "boids50k.npz"
    start = time.perf_counter()
    code, out, _ = run_cli(["boids", "--episodes", "50000", "--steps", "60", "--agents", "5",
                            "--obstacles", "1", "--out", path], capsys)
    elapsed = time.perf_counter() - start
    print(f"50,000 boids episodes generated and saved in {elapsed:.1f} s")
    assert code == 0 and elapsed < 60
    data = ep.load(path)
    assert data["states"].shape == (50000, 60, 7, 4)
    assert speeds(data).max() <= sims.BoidsParams().max_speed * (1 + FLOAT32_SLACK)


# ---- noise: a swarm whose future is uncertain (SwarmNet+) ----

NOISY = sims.Noise(perception=1.0, motor=2.0)


@pytest.mark.parametrize("model", ["boids", "social", "chaser"])
def test_noise_changes_the_episodes_and_is_recorded_but_is_off_by_default(model):
    quiet = sims.simulate(model, 6, steps=20, seed=2)
    noisy = sims.simulate(model, 6, steps=20, seed=2, noise=NOISY)
    assert "noise" not in quiet["meta"] and noisy["meta"]["noise"] == {"perception": 1.0, "motor": 2.0}
    np.testing.assert_array_equal(noisy["states"][:, 0], quiet["states"][:, 0])   # the same starts
    assert not np.allclose(noisy["states"], quiet["states"])
    ep.validate(noisy)


def test_noisy_episodes_are_the_same_whatever_the_chunk_or_the_workers():
    whole = sims.simulate("boids", 30, steps=12, seed=5, noise=NOISY)
    for kwargs in ({"chunk": 7}, {"workers": 2, "chunk": 8}):
        np.testing.assert_array_equal(sims.simulate("boids", 30, steps=12, seed=5, noise=NOISY, **kwargs)["states"],
                                      whole["states"])


def test_perception_noise_of_zero_spread_gives_the_noiseless_rule():
    """Each agent's own copy of the world, with no error in it, is the world: the same
    accelerations as the rule's, for every model."""
    rng = np.random.default_rng(0)
    pos, vel = rng.uniform(-20, 20, (3, 5, 2)), rng.uniform(-5, 5, (3, 5, 2))
    init = {"goal": rng.uniform(-20, 20, (3, 2)), "obstacles": rng.uniform(-20, 20, (3, 2, 2)),
            "chase": np.tile(np.roll(np.eye(5, dtype=np.int8), 1, axis=0), (3, 1, 1))}
    for model in ("boids", "social", "chaser"):
        p = sims.MODELS[model]()
        plain = sims._acceleration(model, "ours", p, pos, vel, init, sims.Noise(), None)
        copied = sims._acceleration(model, "ours", p, pos, vel, init, sims.Noise(perception=1e-300), np.zeros)
        np.testing.assert_allclose(copied, plain, rtol=1e-12, atol=1e-12)


def test_continuations_without_noise_repeat_the_recorded_episode():
    for variant in ("ours", "authors"):
        data = sims.simulate("boids", 3, steps=40, seed=1, variant=variant)
        future = sims.continuations(data, 2, 10, 12, 3, noise=sims.Noise())
        assert future.shape == (3, 12, 7, 4)
        for sample in future:                      # float32 starts: a hair off the float64 run
            np.testing.assert_allclose(sample, data["states"][2, 11:23], atol=2e-3)


def test_continuations_with_noise_spread_and_the_spread_grows_with_the_horizon():
    data = sims.simulate("boids", 2, steps=40, seed=1, noise=NOISY)
    future = sims.continuations(data, 0, 5, 30, 200, seed=3)       # the file's own noise
    spread = future[:, :, 2:, :2].std(axis=0).mean(axis=(1, 2))    # (P,)
    assert spread[0] > 0 and spread[29] > 4 * spread[4] > 0
    again = sims.continuations(data, 0, 5, 30, 200, seed=3)
    np.testing.assert_array_equal(again, future)                   # seeded


def head_on(agents=1):
    """One episode by hand: agents side by side heading straight at an obstacle, the goal behind it."""
    p = sims.BoidsParams()
    kinds = np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * agents, dtype=np.int8)
    states = np.zeros((1, 2, 2 + agents, 4), dtype=np.float32)
    states[0, :, 0, :2] = (60.0, 0.0)                              # goal
    states[0, :, 1, :2] = (0.0, 0.0)                               # obstacle
    states[0, :, 2:, 0] = -40.0
    states[0, :, 2:, 1] = np.linspace(-0.5, 0.5, agents) if agents > 1 else 0.0
    states[0, :, 2:, 2] = 8.0                                      # heading +x
    meta = {"simulator": "boids", "variant": "ours", "params": dataclasses.asdict(p), "agents": agents,
            "obstacles": 1, "steps": 2, "dt": 0.3}
    return ep.validate({"states": states, "node_kind": kinds, "edge_type": ep.edge_types(kinds),
                          "dt": np.float64(0.3), "meta": meta})


def sides(future):
    """Which side each sample's agents pass the obstacle on: the sign of their mean y while
    their x is within the obstacle's radius of its centre (S, A)."""
    x, y = future[:, :, 2:, 0], future[:, :, 2:, 1]
    beside = np.abs(x) < 8.0
    assert beside.any(axis=1).all()                                # every agent gets there
    return np.sign((y * beside).sum(axis=1))


def test_the_noisy_swarm_passes_an_obstacle_on_either_side_and_the_noiseless_one_on_one():
    data = head_on()
    quiet = sides(sims.continuations(data, 0, 0, 30, 4, noise=sims.Noise()))
    assert (quiet == 1).all()                                      # head-on, the rule turns left
    # Perceptual noise moves where the agent sees the obstacle from the first step: 54% / 46%
    # when written. (Motor noise alone, sigma 2, gives 99.5% / 0.5%: the rule has turned left at
    # the first step, before any motor noise has moved the agent off the line.)
    noisy = sides(sims.continuations(data, 0, 0, 30, 200, seed=0, noise=sims.Noise(perception=1.0)))
    assert (noisy > 0).mean() > 0.25 and (noisy < 0).mean() > 0.25


def test_noise_and_continuations_refuse_bad_arguments(tmp_path, capsys):
    with pytest.raises(ValueError, match="motor noise = -1: expected a standard deviation"):
        sims.simulate("boids", 2, noise=sims.Noise(motor=-1))
    data = sims.simulate("boids", 2, steps=10, seed=0)
    for kwargs, message in (({"episode": 2}, "episode = 2: expected a whole number from 0 to 1"),
                            ({"start": 10}, "start = 10: expected a whole number from 0 to 9"),
                            ({"samples": 0}, "samples = 0: expected a whole number >= 1")):
        args = {"episode": 0, "start": 0, "steps": 5, "samples": 2, **kwargs}
        with pytest.raises(ValueError, match=message):
            sims.continuations(data, **args)
    bare = {k: v for k, v in data.items() if k != "meta"}
    with pytest.raises(ValueError, match="needs the file's simulator: its meta"):
        sims.continuations(bare, 0, 0, 5, 2)
    assert sims.main(["boids", "--episodes", "2", "--perception-noise", "nan", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--perception-noise nan: expected a standard deviation" in capsys.readouterr().err


def test_running_on_from_recorded_states_retraces_the_episodes_and_a_moved_state_changes_them():
    for model, variant in (("boids", "ours"), ("social", "authors"), ("chaser", "ours")):
        data = sims.simulate(model, 4, steps=12, seed=3, variant=variant)
        states, kinds = np.asarray(data["states"]), data["node_kind"]
        chase = data.get("chase_graph")
        after = sims.run_from(data["meta"], data["dt"], states[:, 4], kinds, 7, chase)   # (B, 7, N, 4)
        assert after.shape == (4, 7, len(kinds), 4) and after.dtype == np.float32
        # From float32 records, not the float64 the simulator carried: close, not equal.
        np.testing.assert_allclose(after, states[:, 5:], rtol=0, atol=1e-4, err_msg=model)
        moved = states[:, 4].copy()
        moved[:, kinds == ep.AGENT, 2:] += 1.0
        assert np.abs(sims.run_from(data["meta"], data["dt"], moved, kinds, 7, chase) - states[:, 5:]).max() > 0.1
        one = sims.continuations(data, 2, 4, 7, samples=1)[0]
        np.testing.assert_array_equal(one, after[2])             # continuations is run_from of one state


def test_running_on_refuses_states_of_the_wrong_shape_and_a_chaser_without_its_graph():
    data = sims.simulate("chaser", 2, steps=5, seed=0)
    states = np.asarray(data["states"])[:, 0]
    with pytest.raises(ValueError, match=r"expected \(B, 5, 4\), a state of every node"):
        sims.run_from(data["meta"], 0.3, states[:, :3], data["node_kind"], 3, data["chase_graph"])
    with pytest.raises(ValueError, match=r"expected chase of shape \(2, 5, 5\), not \(\)"):
        sims.run_from(data["meta"], 0.3, states, data["node_kind"], 3)
    with pytest.raises(ValueError, match="steps = 0: expected a whole number >= 1"):
        sims.run_from(data["meta"], 0.3, states, data["node_kind"], 0, data["chase_graph"])
