"""robots.py: the e-puck's kinematics and wheels against independent truths, the controller, the
original rules on robots, and a clone swarm of a small trained model, centralised and not."""
import dataclasses
import json

import numpy as np
import pytest

import episodes as ep
import robots
import sims
import swarmnet as sn

ROBOT = robots.EPuck()
TINY = sn.Config(conv=(8, 8, 8), edge=(16, 16), node=(16,), aggregation="mean", readout="kinematic",
                 horizons=(1, 3), epochs=(1, 1), batch=(64, 64), lr=(1e-3, 1e-3))


def euler(pose, v, w, h, steps=20_000):
    """The unicycle by many tiny forward-Euler steps: an independent check of the exact arcs."""
    x, y, th = (pose[..., i].copy() for i in range(3))
    dt = h / steps
    for _ in range(steps):
        x, y, th = x + v * np.cos(th) * dt, y + v * np.sin(th) * dt, th + w * dt
    return np.stack([x, y, th], axis=-1)


def test_units_make_the_epuck_fit_the_boids_scale():
    assert ROBOT.body_radius == pytest.approx(1.48)
    assert ROBOT.top_speed == pytest.approx(10.3, abs=0.01)         # Boids' limit: 10
    assert 2 * ROBOT.body_radius < sims.BoidsParams().size          # two bodies fit in the separation distance


def test_moving_along_arcs_matches_a_fine_integration_and_a_straight_line_when_not_turning():
    rng = np.random.default_rng(0)
    pose = rng.uniform(-5, 5, (3, 4, 3))
    v, w = rng.uniform(-10, 10, (3, 4)), rng.uniform(-8, 8, (3, 4))
    w[0, 0] = 0.0
    np.testing.assert_allclose(robots.move(pose, v, w, 0.3), euler(pose, v, w, 0.3), atol=1e-3)
    straight = robots.move(pose[:1, :1], np.array([[2.0]]), np.array([[0.0]]), 0.5)[0, 0]
    heading = pose[0, 0, 2]
    np.testing.assert_allclose(straight, pose[0, 0] + [np.cos(heading), np.sin(heading), 0.0])


def test_saturation_never_exceeds_the_wheel_limit_and_keeps_the_curvature():
    rng = np.random.default_rng(1)
    v, w = rng.uniform(-40, 40, 1000), rng.uniform(-40, 40, 1000)
    v[:10], w[:10] = rng.uniform(-1, 1, 10), rng.uniform(-1, 1, 10)     # some well within the limit
    vs, ws = robots.saturate(v, w, ROBOT)
    left, right = robots.wheel_speeds(vs, ws, ROBOT)
    fastest = np.maximum(np.abs(left), np.abs(right))
    assert fastest.max() <= ROBOT.max_wheel_speed * (1 + 1e-12)
    np.testing.assert_allclose(vs * w, v * ws, atol=1e-9)            # the same w / v: the same path
    inside = np.maximum(*map(np.abs, robots.wheel_speeds(v, w, ROBOT))) <= ROBOT.max_wheel_speed
    assert inside[:10].all() and not inside.all()
    np.testing.assert_array_equal(vs[inside], v[inside])            # within the limit: untouched
    np.testing.assert_allclose(fastest[~inside], ROBOT.max_wheel_speed)   # beyond: the faster wheel at the limit
    assert np.all(np.sign(vs) == np.sign(v)) and np.all(np.sign(ws) == np.sign(w))


def test_the_controller_tracks_a_constant_velocity_command():
    # Robots facing every way, asked for 6 units per time unit along (0.6, 0.8): the look-ahead
    # point moves at exactly u (up to the control step), whatever the body's heading.
    headings = np.linspace(-np.pi, np.pi, 9)[None, :]
    pose = np.stack([np.zeros_like(headings), np.zeros_like(headings), headings], axis=-1)   # (1, 9, 3)
    u = np.broadcast_to([3.6, 4.8], (1, 9, 2))
    start = robots.look_ahead_point(pose, ROBOT)
    for _ in range(20):                                             # 20 model steps of 0.3
        pose, velocity, saturated = robots.track(pose, u, 0.3, ROBOT, substeps=50)
    travelled = robots.look_ahead_point(pose, ROBOT) - start
    assert not saturated.any()
    np.testing.assert_allclose(velocity, u, atol=0.05)
    np.testing.assert_allclose(travelled, u * 6.0, atol=0.1)
    along = np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)
    np.testing.assert_allclose(along, u / 6.0, atol=0.02)            # and the body has turned to face it


def test_a_command_beyond_the_wheels_is_slowed_but_keeps_its_direction_of_travel():
    pose = np.zeros((1, 1, 3))
    u = np.array([[[30.0, 0.0]]])                                   # three times the top speed
    pose, velocity, saturated = robots.track(pose, u, 0.3, ROBOT)
    assert saturated.all()
    np.testing.assert_allclose(velocity, [[[ROBOT.top_speed, 0.0]]], rtol=1e-9)


@pytest.fixture(scope="module")
def boids_world():
    return robots.make_world("boids", 12, 5, seed=3)


def test_the_original_boids_rules_on_robots_reach_the_goal(boids_world):
    world, starts = boids_world
    run = robots.run_swarm(robots.Rules(), world, starts, 120)
    metrics = robots.behaviour(run, world)
    assert metrics["goal reached"].mean() >= 0.9
    assert metrics["speed"].max() <= ROBOT.top_speed + 1e-6
    centre = run.states[:, -1, :, :2].mean(axis=1)
    assert np.median(np.linalg.norm(centre - world.goal, axis=-1)) < robots.REACH


def test_contacts_are_counted_where_bodies_overlap():
    world = robots.World("boids", "ours", sims.BoidsParams(), 0.3, np.array([ep.GOAL, ep.OBSTACLE] + [ep.AGENT] * 3),
                         goal=np.array([[-100.0, 0.0]]), obstacles=np.array([[[50.0, 0.0]]]))
    poses = np.zeros((1, 2, 3, 3))
    poses[0, :, :, 0] = [[0.0, 2.0, 20.0], [0.0, 4.0, 50.0 - 8.0 - 1.0]]   # two touching, then apart; one in the obstacle
    states = np.concatenate([poses[..., :2], np.zeros((1, 2, 3, 2))], axis=-1)
    run = robots.Run(states, poses, np.zeros((1, 2, 3), dtype=bool))
    metrics = robots.behaviour(run, world)
    assert metrics["robot contacts"].tolist() == [1.0]
    assert metrics["contacts en route"].tolist() == [1.0]           # the centre never reached the goal
    at_goal = robots.World(**{**world.__dict__, "goal": states[:, 0, :, :2].mean(axis=1)})
    assert robots.behaviour(run, at_goal)["contacts en route"].tolist() == [0.0]   # there from the start
    assert metrics["obstacle contacts"].tolist() == [1.0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robots")
    data = sims.simulate("boids", 40, steps=30, seed=0)
    data_path, model_path = str(folder / "boids.npz"), str(folder / "model.npz")
    ep.save(data_path, data)
    model = sn.train(ep.load(data_path), TINY, seed=0, out=model_path, log=lambda text: None)
    return model, model_path, folder


def test_a_clone_swarm_runs_end_to_end_and_its_table_has_every_row(trained, capsys):
    model, model_path, folder = trained
    out, table = folder / "clone.gif", folder / "tables.json"
    assert robots.main(["--model", model_path, "--episodes", "3", "--steps", "12", "--out", str(out),
                        "--json", str(table)]) == 0
    printed = capsys.readouterr().out
    assert out.read_bytes()[:3] == b"GIF"
    saved = json.loads(table.read_text())
    assert saved["command"].startswith("python robots.py --model ") and "--episodes 3" in saved["command"]
    rows = saved["tables"]["5"]["clone"]
    assert [row["metric"] for row in rows] == [name for name, _, _ in robots.METRICS]
    for row in rows:
        assert row["metric"] in printed
        if row["metric"] != "time to goal":                        # 12 steps are too few to arrive
            assert np.isfinite([row["original"], row["clone"], row["W1"]]).all(), row
    tests = saved["tables"]["5"][robots.TEST_TABLE]                 # 12 steps hold no 10-step window of its own
    assert [(row["metric"], row["unit"]) for row in tests] == [("the rules, other starts", "0 windows"),
                                                               ("clone", "0 windows")]
    assert robots.TEST_TABLE in printed and robots.TEST_NOTE in printed
    causes = saved["obstacle contact causes"]["5"]
    assert 0 <= causes["commanded inside"] <= causes["contacts"] and f"clone's {causes['contacts']} obstacle" in printed


def test_the_clone_starts_from_the_originals_first_window_and_then_follows_its_own_policy(trained, boids_world):
    model, _, _ = trained
    world, starts = boids_world
    original = robots.run_swarm(robots.Rules(), world, starts, 15)
    clone = robots.run_swarm(robots.Clone(model), world, starts, 15)
    W = model.config.window
    np.testing.assert_array_equal(clone.states[:, :W], original.states[:, :W])
    assert np.abs(clone.states[:, W:] - original.states[:, W:]).max() > 1e-3


def test_the_decentralised_clone_with_an_infinite_radius_is_the_centralised_one(trained, boids_world):
    model, _, _ = trained
    world, starts = boids_world
    centralised = robots.run_swarm(robots.Clone(model), world, starts, 25)
    everyone = robots.run_swarm(robots.Clone(model, radius=np.inf), world, starts, 25)
    np.testing.assert_allclose(everyone.states, centralised.states, rtol=1e-5, atol=1e-4)
    near = robots.run_swarm(robots.Clone(model, radius=5.0), world, starts, 25)
    assert np.abs(near.states - centralised.states).max() > 0.1


def test_a_decentralised_robot_ignores_what_it_cannot_see(trained, boids_world):
    model, _, _ = trained
    world, starts = boids_world
    window = robots.run_swarm(robots.Rules(), world, starts, model.config.window).states   # (E, W, A, 4)
    nodes = np.concatenate([np.broadcast_to(world.context[:, None], window.shape[:2] + world.context.shape[1:]),
                            window], axis=2)
    policy = robots.Clone(model, radius=10.0)
    u = policy(nodes, world)
    # Move every robot farther than the radius from robot 0 even farther away: robot 0's command stays.
    last = nodes[:, -1, :, :2]
    robot0 = 2                                                      # goal, obstacle, then the robots
    far = np.linalg.norm(last - last[:, robot0:robot0 + 1], axis=-1) > 10.0
    far[:, :2] = False
    away = (last - last[:, robot0:robot0 + 1]) / np.linalg.norm(last - last[:, robot0:robot0 + 1], axis=-1,
                                                                 keepdims=True).clip(1e-9)
    moved = nodes.copy()
    moved[:, :, :, :2] += (30.0 * far[..., None] * away)[:, None]   # straight away from robot 0
    assert far.any()
    np.testing.assert_allclose(policy(moved, world)[:, 0], u[:, 0], rtol=1e-5, atol=1e-5)
    centralised = robots.Clone(model)
    assert np.abs(centralised(moved, world)[:, 0] - centralised(nodes, world)[:, 0]).max() > 1e-4


def test_the_same_model_drives_other_swarm_sizes(trained, capsys):
    _, model_path, folder = trained
    plot = folder / "sizes.png"
    assert robots.main(["--model", model_path, "--episodes", "2", "--steps", "12", "--agents", "3", "10",
                        "--plot", str(plot)]) == 0
    printed = capsys.readouterr().out
    assert "3 robots" in printed and "10 robots" in printed
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_picture_with_radii_shows_the_original_the_centralised_clone_and_the_smallest_radius(trained, monkeypatch):
    _, model_path, folder = trained
    drawn = []
    monkeypatch.setattr(robots, "plot_episode", lambda runs, *args, **kwargs: drawn.append(list(runs)))
    assert robots.main(["--model", model_path, "--episodes", "2", "--steps", "10", "--radius", "20", "10", "40",
                        "--out", str(folder / "radius.png")]) == 0
    assert drawn == [["original", "clone", "clone, radius 10"]]


def test_bad_arguments_fail_before_any_work(trained, capsys):
    _, model_path, folder = trained
    for extra, message in ((["--episodes", "0"], "--episodes 0: expected a whole number >= 1"),
                           (["--agents", "1"], "--agents 1: expected swarms of 2 robots or more"),
                           (["--radius", "0"], "--radius 0.0: expected distances > 0"),
                           (["--steps", "5"], "--steps 5: expected more than the model's window of 7"),
                           (["--episode", "20"], "--episode 20: expected 0 to 19"),
                           (["--behaviour", "chaser"], "the model was trained on boids data"),
                           (["--plot", str(folder / "x.png")], "--plot: expected several --agents"),
                           (["--out", str(folder / "x.txt")], "--out " + str(folder / "x.txt") + ": expected a file name"),
                           (["--agents", "3", "5", "--plot", str(folder / "x.jpg")], "--plot " + str(folder / "x.jpg")),
                           (["--every", "0"], "--every 0: expected a whole number >= 1"),
                           (["--relabel", str(folder / "x.txt")], "--relabel " + str(folder / "x.txt")),
                           (["--relabel", str(folder / "x.npz"), "--augment", "1"], "--relabel with --augment")):
        assert robots.main(["--model", model_path] + extra) == 2, extra
        assert message in capsys.readouterr().err, extra
    assert robots.main(["--model", str(folder / "missing.npz")]) == 2


def test_the_two_commands_are_the_predicted_velocity_and_the_predicted_change_of_position(trained, boids_world):
    model, _, _ = trained
    world, starts = boids_world
    window = robots.run_swarm(robots.Rules(), world, starts, model.config.window).states
    nodes = np.concatenate([np.broadcast_to(world.context[:, None], window.shape[:2] + world.context.shape[1:]),
                            window], axis=2)
    graph = sn.Graph.build(world.node_kind, ep.edge_types(world.node_kind))
    prediction, _ = sn.rollout_forward(nodes.astype(np.float32), model.params, model.config, graph, model.scales, 1)
    np.testing.assert_allclose(robots.Clone(model, "velocity")(nodes, world), prediction[:, 0, :, 2:], rtol=1e-6)
    np.testing.assert_allclose(robots.Clone(model)(nodes, world),
                               (prediction[:, 0, :, :2] - nodes[:, -1, 2:, :2]) / world.dt, rtol=1e-4, atol=1e-3)
    with pytest.raises(ValueError, match="command 'speed': expected one of displacement, velocity"):
        robots.Clone(model, "speed")


# ---- Augmenting and replacing: SwarmNet's robots among the rules' robots -------------------------

def test_augment_and_replace_with_none_are_the_plain_original_swarm_to_the_bit(trained):
    model, _, _ = trained
    world, starts = robots.make_world("boids", 4, 5, seed=1)       # robots.py's starts: seed 1
    plain = robots.run_swarm(robots.Rules(), world, starts, 15)
    for flags in ({"augment": 0}, {"replace": 0}):
        _, runs, _, _ = robots.newcomers_against_originals(model, None, 4, 5, 15, 1, log=lambda text: None, **flags)
        for run in runs.values():
            for got, want in ((run.states, plain.states), (run.poses, plain.poses), (run.saturated, plain.saturated)):
                np.testing.assert_array_equal(got, want)
    nobody = robots.run_swarm(robots.Clone(model), world, starts, 15, driven=np.zeros(5, dtype=bool))
    np.testing.assert_array_equal(nobody.states, plain.states)


def test_replacing_every_robot_is_the_clone_swarm(trained):
    model, _, _ = trained
    _, runs, driven, _ = robots.newcomers_against_originals(model, None, 3, 5, 15, 1, replace=5,
                                                            log=lambda text: None)
    _, clone_runs, _ = robots.clone_against_original(model, None, 3, 5, 15, 1, log=lambda text: None)
    assert driven["5 replaced"].all()
    np.testing.assert_array_equal(runs["5 replaced"].states, clone_runs["clone"].states)
    np.testing.assert_array_equal(runs["original"].states, clone_runs["original"].states)


def lead_and_newcomer(newcomer_at):
    """Two episodes of a robot heading for a goal far ahead, with a newcomer at newcomer_at[e] (E, 2)
    moving alongside; Boids that see 20 units (the default sees everybody, however far)."""
    params = sims.BoidsParams(vision=20.0)
    world = robots.World("boids", "ours", params, 0.3, np.array([ep.GOAL, ep.OBSTACLE, ep.AGENT, ep.AGENT]),
                         goal=np.array([[200.0, 0.0]] * 2), obstacles=np.array([[[0.0, 150.0]]] * 2))
    starts = np.zeros((2, 2, 4))
    starts[:, :, 2] = 3.0                                           # both moving along +x at 3
    starts[:, 1, :2] = newcomer_at
    return world, starts


def test_the_originals_rules_see_the_newcomers_as_neighbours(trained):
    model, _, _ = trained
    W = model.config.window
    # Episode 0: the newcomer 2 units in front of the original, inside its separation distance;
    # episode 1: the same newcomer 300 units away, out of its sight.
    world, starts = lead_and_newcomer(np.array([[2.0, 0.0], [0.0, 300.0]]))
    run = robots.run_swarm(robots.Clone(model), world, starts, W + 4, driven=[False, True])
    alone_world = robots.first_robots(world, 1)
    alone = robots.run_swarm(robots.Rules(), alone_world, starts[:, :1], W + 4)
    p = world.params
    for t in range(W, W + 4):                                       # SwarmNet drives the newcomer from step W
        # The original's command by hand: the simulator's rule on every robot's state at t - 1.
        pos, vel = run.states[:, t - 1, :, :2], run.states[:, t - 1, :, 2:]
        acc = sims.boids_acceleration(pos, vel, world.goal, world.obstacles, p)
        u = sims.integrate(pos, vel, acc, world.dt, p.max_speed, p.max_acceleration)[1]
        pose, velocity, _ = robots.track(run.poses[:, t - 1, :1], u[:, :1], world.dt, ROBOT)
        np.testing.assert_allclose(run.poses[:, t, :1], pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.states[:, t, :1, 2:], velocity, rtol=0, atol=1e-12)
    # In front, the newcomer pushes the original off its lone course; far away it changes nothing.
    assert np.abs(run.states[0, W:, 0] - alone.states[0, W:, 0]).max() > 0.1
    np.testing.assert_allclose(run.states[1, :, 0], alone.states[1, :, 0], rtol=0, atol=1e-12)
    # And the newcomer is SwarmNet's: under the rules it would have gone elsewhere.
    rules = robots.run_swarm(robots.Rules(), world, starts, W + 4)
    np.testing.assert_array_equal(run.states[:, :W], rules.states[:, :W])
    assert np.abs(run.states[:, W:, 1] - rules.states[:, W:, 1]).max() > 1e-3


def test_taking_robots_out_of_a_chase_keeps_it_a_ring():
    ring = np.zeros((1, 5, 5))
    ring[0, [1, 2, 3, 4, 0], [0, 1, 2, 3, 4]] = 1                  # robot i chases i + 1 ([target, chaser])
    world = robots.World("chaser", "ours", sims.ChaserParams(), 0.3, np.full(5, ep.AGENT), chase=ring)
    three = robots.first_robots(world, 3)
    assert three.node_kind.tolist() == [ep.AGENT] * 3
    expected = np.zeros((1, 3, 3))
    expected[0, [1, 2, 0], [0, 1, 2]] = 1                          # 2 chased 3, who led through 4 to 0
    np.testing.assert_array_equal(three.chase, expected)
    np.testing.assert_array_equal(robots.first_robots(world, 5).chase, ring)


def test_the_newcomers_tables_have_every_metric_for_both_groups_and_the_picture_marks_them(trained, capsys):
    _, model_path, folder = trained
    out, table = folder / "augment.png", folder / "augment.json"
    assert robots.main(["--model", model_path, "--episodes", "3", "--steps", "12", "--agents", "4", "--augment", "2",
                        "--out", str(out), "--json", str(table)]) == 0
    printed = capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "4 robots + 2 SwarmNet newcomers" in printed
    saved = json.loads(table.read_text())["tables"]["4"]
    groups = saved[robots.ROBOTS_TABLE]
    assert [row["metric"] for row in groups] == [name for name, _, _ in robots.ROBOT_METRICS]
    for row in groups:
        if row["metric"] != "time to goal":                        # 12 steps are too few to arrive
            assert np.isfinite([row[column] for column in robots.GROUP_COLUMNS]).all(), row
    swarm = saved[robots.SWARM_TABLE]
    assert [row["metric"] for row in swarm] == [name for name, _, _ in robots.METRICS]
    assert set(swarm[0]) == {"metric", "unit", "original", "2 newcomers", "W1", "all rules", "W1 all rules"}
    assert [row["metric"] for row in saved[robots.TEST_TABLE]] == ["the rules alone", "2 newcomers"]


def test_the_newcomers_test_compares_the_groups_windows_and_the_rules_alone_calibrate_it(trained):
    model, _, _ = trained
    for flags, windows in (({"augment": 2}, 3 * 7 * 1), ({"replace": 2}, 3 * 5 * 1)):
        *_, tables = robots.newcomers_against_originals(model, None, 3, 5, 20, 1, log=lambda text: None, **flags)
        columns, rows = tables[robots.TEST_TABLE]
        assert columns == robots.TEST_COLUMNS and [row[1] for row in rows] == [f"{windows} windows"] * 2
        assert all(energy >= 0 and 0 < p <= 1 for _, _, energy, p in rows), rows


def test_the_groups_are_split_by_the_mask_and_the_picture_draws_them_apart(trained, boids_world, monkeypatch):
    _, model_path, folder = trained
    world, starts = boids_world
    run = robots.run_swarm(robots.Rules(), world, starts, 12)
    values = robots.robot_behaviour(run, world, since=7)
    driven = np.broadcast_to(np.arange(5) >= 3, (len(starts), 5))
    rules, swarmnet = robots.by_group(values, driven)
    np.testing.assert_array_equal(swarmnet["speed"], values["speed"][:, :, 3:].ravel())
    np.testing.assert_array_equal(rules["robot contacts"], values["robot contacts"][:, :3].ravel())
    assert values["robot contacts"].sum() == 2 * robots.behaviour(run, world)["robot contacts"].sum()
    drawn = []
    monkeypatch.setattr(robots, "plot_episode", lambda runs, *args, driven=None, **kwargs: drawn.append(
        (list(runs), {label: mask[0].tolist() for label, mask in driven.items()})))
    assert robots.main(["--model", model_path, "--episodes", "2", "--steps", "10", "--agents", "5", "--replace", "2",
                        "--out", str(folder / "replace.png")]) == 0
    assert drawn == [(["original", "2 replaced"], {"original": [False] * 5, "2 replaced": [False] * 3 + [True] * 2})]


def test_bad_counts_of_swarmnet_robots_are_refused_before_any_work(trained, capsys):
    _, model_path, folder = trained
    for extra, message in ((["--augment", "-1"], "--augment -1: expected a whole number >= 0"),
                           (["--replace", "-2"], "--replace -2: expected a whole number >= 0"),
                           (["--replace", "6"], "--replace 6: expected 0 to the swarm's 5 robots"),
                           (["--agents", "5", "3", "--replace", "4"],
                            "--replace 4: expected 0 to the swarm's 3 robots"),
                           (["--augment", "1", "--radius", "10"], "--radius with --augment: expected one or the other"),
                           (["--replace", "1", "--agents", "3", "5", "--plot", str(folder / "x.png")],
                            "--plot with --replace: expected one or the other")):
        assert robots.main(["--model", model_path, "--episodes", "2", "--steps", "10"] + extra) == 2, extra
        assert message in capsys.readouterr().err, extra
    with pytest.raises(SystemExit):                                 # argparse: one of the two
        robots.main(["--model", model_path, "--augment", "1", "--replace", "1"])
    assert "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--augment 1 and --replace 1: expected one of them, not both"):
        robots.check_newcomers(1, 1, 5)


# ---- Could anyone tell? ---------------------------------------------------------------------------

def gaussian_blocks(rng, shift, blocks=20, windows=30):
    """Blocks of windows with a shared offset each (windows of one episode are alike), every other
    block labelled True and moved by `shift` in every feature."""
    labels = np.arange(blocks) % 2 == 1
    return [rng.normal(rng.normal(0, 0.5, 3) + shift * label, 1, (windows, 3)) for label in labels], labels


def test_the_energy_distance_is_that_of_the_definition_and_its_p_value_is_calibrated():
    rng = np.random.default_rng(0)
    blocks, labels = gaussian_blocks(rng, 0.0, blocks=4, windows=5)
    energy, _ = robots.energy_test(blocks, labels, rng, permutations=9)
    X = np.concatenate(blocks)
    X = (X - X.mean(0)) / X.std(0)
    mine = np.repeat(labels, 5)
    d = lambda a, b: np.mean(np.linalg.norm(a[:, None] - b[None], axis=-1))
    assert energy == pytest.approx(2 * d(X[mine], X[~mine]) - d(X[mine], X[mine]) - d(X[~mine], X[~mine]))
    # Same distribution: p spreads over (0, 1]; shifted by one standard deviation: p near 1/1000.
    same = [robots.energy_test(*gaussian_blocks(rng, 0.0), rng, 199)[1] for _ in range(20)]
    assert sum(p < 0.05 for p in same) <= 3 and max(same) > 0.5
    assert all(robots.energy_test(*gaussian_blocks(rng, 1.0), rng, 199)[1] < 0.01 for _ in range(5))


def test_the_energy_test_in_parts_of_a_few_rows_is_the_test_in_one_part():
    rng = np.random.default_rng(2)
    blocks, labels = gaussian_blocks(rng, 0.3, blocks=6, windows=7)
    whole = robots.energy_test(blocks, labels, np.random.default_rng(3), 99, rows=42)
    parts = robots.energy_test(blocks, labels, np.random.default_rng(3), 99, rows=5)
    assert parts[0] == pytest.approx(whole[0], rel=1e-12) and parts[1] == whole[1]
    one_row = robots.energy_test(blocks, labels, np.random.default_rng(3), 99, rows=1)
    assert one_row[0] == pytest.approx(whole[0], rel=1e-12)


def test_permuting_whole_blocks_does_not_take_alike_windows_of_one_episode_for_a_difference():
    # Each block's offset makes its windows alike: permuting windows one by one would reject, blocks do not.
    rng = np.random.default_rng(1)
    blocks, labels = gaussian_blocks(rng, 0.0)
    blocks = [b * 0.2 + 3 * rng.normal(size=3) for b in blocks]
    _, p_blocks = robots.energy_test(blocks, labels, rng, 199)
    windows = [row[None] for b in blocks for row in b]
    _, p_windows = robots.energy_test(windows, np.repeat(labels, 30), rng, 199)
    assert p_blocks > 0.05 and p_windows < 0.01


class HalfSpeed(robots.Rules):
    """A deliberately wrong rule: the original's velocity, halved."""

    def __call__(self, window, world):
        return 0.5 * super().__call__(window, world)


def test_the_test_does_not_tell_two_runs_of_the_rules_apart_and_does_tell_a_wrong_rule():
    world, starts = robots.make_world("boids", 12, 5, seed=3)
    other_world, other_starts = robots.make_world("boids", 12, 5, seed=4)
    features = lambda policy, w, s: robots.window_features(robots.run_swarm(policy, w, s, 60), w, since=7)
    original = features(robots.Rules(), world, starts)
    rng = np.random.default_rng(0)
    again = robots.imitation_row("again", *robots.side_by_side(original, features(robots.Rules(), other_world,
                                                                                  other_starts)), rng)
    wrong = robots.imitation_row("wrong", *robots.side_by_side(original, features(HalfSpeed(), world, starts)), rng)
    assert again[1] == wrong[1] == f"{12 * 5 * 5 * 2} windows"
    assert again[3] > 0.05 and wrong[3] < 0.01 and wrong[2] > 5 * again[2], (again, wrong)


class IntoTheObstacle(robots.Rules):
    """A policy that asks every robot to drive through the obstacle's centre at the Boids' top speed."""
    window = 7

    def __call__(self, window, world):
        points = window[:, -1, world.node_kind == ep.AGENT, :2]
        towards = world.obstacles[:, :1] - points                  # (E, A, 2)
        return 10.0 * towards / np.maximum(np.linalg.norm(towards, axis=-1, keepdims=True), 1e-9)


def test_an_obstacle_contact_is_the_prediction_s_when_the_policy_asked_for_a_point_inside():
    world, starts = robots.make_world("boids", 6, 5, seed=2)
    straight = robots.contact_causes(IntoTheObstacle(), robots.run_swarm(IntoTheObstacle(), world, starts, 40), world)
    assert straight["contacts"] > 6 * 5 and straight["commanded inside"] > 0.5 * straight["contacts"], straight
    rules = robots.Rules()
    rules.window = 7
    by_rules = robots.contact_causes(rules, robots.run_swarm(rules, world, starts, 40), world)
    assert by_rules["commanded inside"] == 0 and by_rules["contacts"] < straight["contacts"] / 10, by_rules


def test_relabelled_windows_are_the_clone_s_own_states_continued_by_the_rules(trained, boids_world):
    model, _, _ = trained
    world, starts = boids_world
    run = robots.run_swarm(robots.Clone(model), world, starts, 20)
    W, H = model.config.window, 3
    data = robots.relabelled(run, world, model.info["data_meta"], W, H, every=4)
    last = [7, 11, 15, 19]                                          # from the clone's first own step on
    states, agents = data["states"], world.node_kind == ep.AGENT
    assert states.shape == (12 * 4, W + H, len(world.node_kind), 4) and data["meta"]["steps"] == W + H
    ep.validate(data)
    for e in (0, 11):
        for l, t in enumerate(last):
            np.testing.assert_array_equal(states[4 * e + l, :W, agents].transpose(1, 0, 2),
                                          run.states[e, t - W + 1:t + 1].astype(np.float32))
    np.testing.assert_array_equal(states[:, :, ~agents], np.repeat(world.context, 4, axis=0)[:, None]
                                  .repeat(W + H, axis=1).astype(np.float32))
    # The first step after each window is the rules' (v + a dt, then p + v dt) from its last state,
    # where no obstacle's surface stops it, and not what the clone itself did next.
    windows = run.states[:, np.array(last[:3])[:, None] + np.arange(1 - W, 1)].reshape(36, W, 5, 4)
    context = np.repeat(world.context, 3, axis=0)[:, None].repeat(W, axis=1)
    many = dataclasses.replace(world, goal=np.repeat(world.goal, 3, axis=0), obstacles=np.repeat(world.obstacles, 3, axis=0))
    velocity = robots.Rules()(np.concatenate([context, windows], axis=2), many)          # (36, 5, 2)
    position = windows[:, -1, :, :2] + world.dt * velocity
    ours = states.reshape(12, 4, W + H, -1, 4)[:, :3].reshape(36, W + H, -1, 4)[:, W][:, agents]
    free = np.linalg.norm(position[:, :, None] - many.obstacles[:, None], axis=-1).min(-1) > world.obstacle_radius
    assert free.mean() > 0.9
    np.testing.assert_allclose(ours[free], np.concatenate([position, velocity], -1)[free], rtol=0, atol=1e-4)
    clone_next = run.states[:, np.array(last[:3]) + 1].reshape(36, 5, 4)
    assert np.abs(ours - clone_next).max() > 0.1


def test_a_chaser_s_relabelled_windows_keep_each_episode_s_chase_graph():
    world, starts = robots.make_world("chaser", 3, 5, seed=0)
    run = robots.run_swarm(robots.Rules(), world, starts, 12)
    meta = {**sims.simulate("chaser", 1, steps=2)["meta"], "graph": "chase"}
    data = robots.relabelled(run, world, meta, 7, 2, every=2)        # windows ending at 7, 9, 11
    assert data["states"].shape == (9, 9, 5, 4)
    np.testing.assert_array_equal(data["chase_graph"], np.repeat(world.chase, 3, axis=0))
    np.testing.assert_array_equal(data["edge_type"], sims.with_chase_graph(data)["edge_type"])
    assert (data["edge_type"] == ep.AGENT_EDGE).sum() == 9 * 5          # each robot chases one
    # The first step after episode e's windows is its own chase's: the rules' velocity, then p + v dt.
    velocity = robots.Rules()(run.states[:, 7:8], world)                # (3, 5, 2)
    expected = np.concatenate([run.states[:, 7, :, :2] + world.dt * velocity, velocity], axis=-1)
    np.testing.assert_allclose(data["states"][::3, 7], expected.astype(np.float32), rtol=0, atol=1e-4)
    other = dataclasses.replace(world, chase=world.chase[::-1])
    assert np.abs(robots.Rules()(run.states[:, 7:8], other) - velocity).max() > 0.1


def test_relabel_writes_a_file_that_trains_beside_the_demonstrations(trained, capsys):
    _, model_path, folder = trained
    out = folder / "relabelled.npz"
    assert robots.main(["--model", model_path, "--episodes", "2", "--steps", "15", "--seed", "2",
                        "--relabel", str(out), "--every", "3"]) == 0
    assert f"wrote {out}: 6 windows of the clone's 7 states, each continued 3 steps" in capsys.readouterr().out
    relabelled = ep.load(str(out))
    assert relabelled["meta"]["relabelled"] == {"run": "clone", "episodes": 2, "window": 7, "horizon": 3,
                                                "every": 3, "seed": 2}
    model = sn.train([ep.load(str(folder / "boids.npz")), relabelled], TINY, seed=0, log=lambda text: None)
    assert len(model.info["more_files"]) == 1


def test_relabel_of_the_original_run_continues_the_rules_own_windows_and_as_many_as_the_clone_s(trained, capsys):
    model, model_path, folder = trained
    files = {run: folder / f"relabelled_{run}.npz" for run in ("clone", "original")}
    for run, out in files.items():
        assert robots.main(["--model", model_path, "--episodes", "4", "--steps", "30", "--seed", "2",
                            "--relabel", str(out), "--every", "3", "--relabel-run", run,
                            "--json", str(out.with_suffix(".json"))]) == 0
    assert f"wrote {files['original']}: 32 windows of the original's 7 states" in capsys.readouterr().out
    tables = [json.loads(files[run].with_suffix(".json").read_text()) for run in ("clone", "original")]
    assert tables[0]["tables"] == tables[1]["tables"]                      # only the relabelled file changes
    causes = [table["obstacle contact causes"]["5"] for table in tables]
    assert causes[0] == causes[1] and causes[0]["commanded inside"] > 0    # the clone's, in both
    clone, original = (ep.load(str(files[run])) for run in ("clone", "original"))
    assert original["meta"]["relabelled"]["run"] == "original" and original["states"].shape == clone["states"].shape
    # The windows are the rules' own run from the same starts: the one robots.py compares the clone with.
    world, starts = robots.world_like_training(model, None, 4, None, 2)
    rules_run = robots.run_swarm(robots.Rules(), world, starts, 30)
    agents = original["node_kind"] == ep.AGENT
    np.testing.assert_array_equal(original["states"][0, :7][:, agents], rules_run.states[0, 1:8].astype(np.float32))
    assert np.abs(original["states"][:, :7] - clone["states"][:, :7]).max() > 0.1      # not the clone's windows
