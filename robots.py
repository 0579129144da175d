"""robots.py: a clone swarm of e-puck robots driven by a trained SwarmNet, measured against the original.

    python robots.py --model boids_model.npz --episodes 20 --out clone.gif       # the clone beside the original
    python robots.py --model chaser_model.npz --behaviour chaser --episodes 20
    python robots.py --model boids_model.npz --agents 3 5 10 20                  # one model, other swarm sizes
    python robots.py --model boids_model.npz --radius 80 40 20 10 --plot radius.png   # decentralised
    python robots.py --model boids_model.npz --agents 5 --augment 2 --out augment.png   # 2 SwarmNet robots join 5
    python robots.py --model boids_model.npz --agents 10 --replace 5                    # SwarmNet drives 5 of 10

The paper's second use of SwarmNet: a model trained on Boids or chaser trajectories drives
differential-drive robots, compared with the same robots from the same starts under the original
rules (docs/clone_swarms.md: the units, the controller, the metrics; contacts are counted, not simulated).
And the paper's augmented swarm (its Fig. 2): SwarmNet's robots join robots that keep the rules
(--augment) or take some of them over (--replace), measured against the rules' robots of the same
swarm and against the swarm without them.
"""
import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np

import episodes as ep
import plots
import sims
import swarmnet as sn

# Shape legend: E episodes, T recorded steps, N nodes (context first, then robots), A robots,
# K obstacles; a pose is (x, y, th) of the axle's centre, a state (x, y, vx, vy) of the
# look-ahead point.


# ---- 1. The robot: units, wheels and kinematics -------------------------------------------------

UNIT_METRES = 0.025      # one arena unit
TIME_SECONDS = 2.0       # one time unit (the simulators' second)


@dataclasses.dataclass(frozen=True)
class EPuck:
    """The e-puck in arena units and time units (metres / UNIT_METRES, seconds / TIME_SECONDS)."""
    wheel_radius: float = 0.0205 / UNIT_METRES      # 0.82
    axle: float = 0.052 / UNIT_METRES               # 2.08, between the wheels
    max_wheel_speed: float = 6.28 * TIME_SECONDS    # 12.56 rad per time unit
    body_radius: float = 0.037 / UNIT_METRES        # 1.48
    look_ahead: float = 0.04 / UNIT_METRES          # 1.6: the controller's d (docs/clone_swarms.md)

    @property
    def top_speed(self):
        """Both wheels at their limit: 10.3 units per time unit."""
        return self.wheel_radius * self.max_wheel_speed


def wheel_speeds(v, w, robot):
    """Forward speed v and turn rate w (E, A) -> the left and right wheels' angular speeds."""
    half = w * robot.axle / 2
    return (v - half) / robot.wheel_radius, (v + half) / robot.wheel_radius


def saturate(v, w, robot):
    """(v, w) with both wheels scaled by one factor when one exceeds the limit, keeping the curvature w / v."""
    left, right = wheel_speeds(v, w, robot)
    scale = np.maximum(1.0, np.maximum(np.abs(left), np.abs(right)) / robot.max_wheel_speed)
    return v / scale, w / scale


def move(pose, v, w, h):
    """Drive for time h at constant (v, w): pose (E, A, 3) -> pose, exactly along the arc, whose chord
    v h sinc(w h / 2 pi) needs no branch for w = 0."""
    turn = w * h
    chord = v * h * np.sinc(turn / (2 * np.pi))
    middle = pose[..., 2] + turn / 2
    return np.stack([pose[..., 0] + chord * np.cos(middle), pose[..., 1] + chord * np.sin(middle),
                     pose[..., 2] + turn], axis=-1)


# ---- 2. The controller: a desired velocity -> wheel commands ------------------------------------

def _heading(pose):
    """Unit vectors along and across the robot: e, e_perp (E, A, 2)."""
    cos, sin = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return np.stack([cos, sin], axis=-1), np.stack([-sin, cos], axis=-1)


def look_ahead_point(pose, robot):
    """Where the robot is, as the swarm sees it: d ahead of the axle's centre (E, A, 2)."""
    along, _ = _heading(pose)
    return pose[..., :2] + robot.look_ahead * along


def look_ahead_command(pose, u, robot):
    """The forward speed and turn rate (E, A) that move the look-ahead point at the desired velocity
    u (E, A, 2): v = u.e, w = u.e_perp / d, since the point moves at v e + d w e_perp."""
    along, across = _heading(pose)
    return (u * along).sum(-1), (u * across).sum(-1) / robot.look_ahead


def track(pose, u, duration, robot, substeps=10):
    """Hold the desired velocity u (E, A, 2) for `duration` in `substeps` control steps, each driving
    look_ahead_command's (v, w), which move the look-ahead point at u. -> (pose, the point's velocity
    at the end, v e + d w e_perp (E, A, 2), whether a wheel saturated (E, A))."""
    h = duration / substeps
    saturated = np.zeros(pose.shape[:-1], dtype=bool)
    for _ in range(substeps):
        v, w = look_ahead_command(pose, u, robot)
        v_wheels, w_wheels = saturate(v, w, robot)
        saturated |= np.abs(v_wheels - v) + np.abs(w_wheels - w) > 1e-12
        pose = move(pose, v_wheels, w_wheels, h)
    along, across = _heading(pose)
    return pose, v_wheels[..., None] * along + (robot.look_ahead * w_wheels)[..., None] * across, saturated


# ---- 3. The world: starts and context ------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class World:
    """What the swarm lives in, for E episodes: the behaviour's rule, its parameters and its context."""
    behaviour: str
    variant: str
    params: object
    dt: float
    node_kind: np.ndarray                 # (N,) context first, then the robots, as in training
    goal: np.ndarray = None               # (E, 2), Boids only
    obstacles: np.ndarray = None          # (E, K, 2), Boids only
    chase: np.ndarray = None              # (E, A, A), 1 where the destination chases the source: the chaser only

    @property
    def context(self):
        """The context nodes' states (E, N - A, 4): goal and obstacles, standing still."""
        if self.behaviour == "chaser":
            return np.zeros((len(self.chase), 0, 4))
        places = np.concatenate([self.goal[:, None], self.obstacles], axis=1)       # (E, 1 + K, 2)
        return np.concatenate([places, np.zeros_like(places)], axis=-1)

    @property
    def obstacle_radius(self):
        return getattr(self.params, "obstacle_radius", 0.0)


def make_world(behaviour, episodes, agents, seed, params=None, variant="ours", obstacles=None, dt=0.3):
    """Fresh starts and context for `episodes` episodes, drawn by the simulator (sims.simulate's
    episode i of `seed`). -> (World, start states (E, A, 4))."""
    data = sims.simulate(behaviour, episodes, agents=agents, obstacles=obstacles, steps=2, dt=dt, seed=seed,
                         params=params, variant=variant)
    first = data["states"][:, 0].astype(np.float64)                # (E, N, 4)
    kind = data["node_kind"]
    params = sims.VARIANTS[variant][behaviour]() if params is None else params   # as simulate() took them
    if behaviour == "chaser":
        world = World(behaviour, variant, params, dt, kind, chase=data["chase_graph"].astype(np.float64))
    else:
        world = World(behaviour, variant, params, dt, kind, goal=first[:, kind == ep.GOAL, :2][:, 0],
                      obstacles=first[:, kind == ep.OBSTACLE, :2])
    return world, first[:, kind == ep.AGENT]


def first_robots(world, n):
    """The same world with only its first n robots (the others taken out, the context kept). In a
    chase, a robot that chased one taken out now chases what that one chased, through any number
    of them: a ring of the first n stays a ring."""
    context = int((world.node_kind != ep.AGENT).sum())             # context first, then the robots
    if world.chase is None:
        return dataclasses.replace(world, node_kind=world.node_kind[:context + n])
    chases = world.chase.transpose(0, 2, 1) > 0                    # [e, i, j]: i chases j (E, A, A)
    then = lambda a, b: np.matmul(a.astype(np.int64), b.astype(np.int64)) > 0    # relations composed
    among_gone = chases[:, n:, n:]
    leads = itself = np.eye(len(among_gone[0]), dtype=bool)        # where chasing one taken out leads
    for _ in range(len(itself)):
        leads = itself | then(among_gone, leads)
    chase = (chases[:, :n, :n] | then(then(chases[:, :n, n:], leads), chases[:, n:, :n])) & ~np.eye(n, dtype=bool)
    return dataclasses.replace(world, node_kind=world.node_kind[:context + n],
                               chase=chase.transpose(0, 2, 1).astype(world.chase.dtype))


# ---- 4. The closed loop: policies drive the robots ----------------------------------------------
# A policy maps the window of the swarm's observed states (E, W, N, 4), context included, to every
# robot's desired velocity for the next step (E, A, 2).

class Rules:
    """The original swarm: its rules' next velocity, sims.integrate's v + a dt, for every robot."""
    window = 1

    def __call__(self, window, world):
        states = window[:, -1, world.node_kind == ep.AGENT]                # (E, A, 4)
        pos, vel = states[..., :2], states[..., 2:]
        if world.behaviour == "chaser":
            acc = sims.chaser_acceleration(pos, world.chase)
        else:
            acc = sims.RULES[world.variant, "boids"](pos, vel, world.goal, world.obstacles, world.params)
        return sims.integrate(pos, vel, acc, world.dt, world.params.max_speed, world.params.max_acceleration)[1]


COMMANDS = ("displacement", "velocity")


class Clone:
    """SwarmNet as the policy: centralised (`radius` None), or decentralised, each robot hearing only
    what is within `radius` of it (visible_edges); one round of messages makes that exactly each
    robot running SwarmNet on its own neighbourhood."""

    def __init__(self, model, command="displacement", radius=None):
        if command not in COMMANDS:
            raise ValueError(f"command '{command}': expected one of {', '.join(COMMANDS)}")
        self.model, self.command, self.radius = model, command, radius
        self.window = model.config.window
        self.chase = (model.info.get("data_meta") or {}).get("graph") == "chase"   # trained on the chase graph

    def graph(self, window, world):
        """The edges of training: every pair, or for a model trained on the chase graph each episode's
        own (world.chase); with a radius only those each robot sees at the window's last step."""
        if self.radius is None and not self.chase:
            return sn.Graph.build(world.node_kind, ep.edge_types(world.node_kind))     # cheap enough for every step
        if self.chase and world.chase is None:
            raise ValueError(f"the model was trained on chase graphs; expected a chaser world, not {world.behaviour}")
        if self.chase:
            edges = np.where(world.chase == 1, ep.AGENT_EDGE, ep.NO_EDGE)       # (E, N, N): a chaser has no context
        else:
            edges = np.broadcast_to(ep.edge_types(world.node_kind), (len(window),) + (len(world.node_kind),) * 2)
        if self.radius is not None:
            edges = np.where(visible_edges(window[:, -1], world, self.radius) > 0, edges, ep.NO_EDGE)
        return sn.BatchGraph.from_edge_types(world.node_kind, edges)

    def __call__(self, window, world):
        model = self.model
        prediction, _ = sn.rollout_forward(window.astype(np.float32), model.params, model.config,
                                           self.graph(window, world), model.scales, 1, keep=False)
        following = prediction[:, 0].astype(np.float64)            # (E, A, 4)
        if self.command == "velocity":
            return following[..., 2:]
        return (following[..., :2] - window[:, -1, world.node_kind == ep.AGENT, :2]) / world.dt


def _distances(a, b):
    """Every distance between the points a (..., n, 2) and b (..., m, 2): (..., n, m)."""
    return np.sqrt(((a[..., :, None, :] - b[..., None, :, :]) ** 2).sum(-1))


def visible_edges(states, world, radius):
    """Every episode's edges (E, N, N) without those from robots farther than `radius` from the
    destination, or obstacles whose surface is farther; the goal is always seen. states (E, N, 4)."""
    kind = world.node_kind
    distance = _distances(states[..., :2], states[..., :2])                         # (E, src, dst)
    distance = np.where((kind == ep.OBSTACLE)[None, :, None], distance - world.obstacle_radius, distance)
    seen = (distance <= radius) | (kind == ep.GOAL)[None, :, None]
    return np.where(seen, ep.edge_types(kind)[None], ep.NO_EDGE)


@dataclasses.dataclass
class Run:
    """One swarm's episodes: observed states (E, T, A, 4), poses (E, T, A, 3), saturated wheels (E, T, A)."""
    states: np.ndarray
    poses: np.ndarray
    saturated: np.ndarray


def commands(policy, window, world, driven):
    """Every robot's desired velocity for the next step (E, A, 2): `policy`'s for the robots it drives
    (driven (E, A) bool), the rules' for the others. Both see the same window of every node, so the
    rules' robots take the policy's robots for ordinary neighbours, and the policy sees everybody."""
    if driven.all():
        return policy(window, world)
    rules = Rules()(window[:, -1:], world)
    if not driven.any():
        return rules
    return np.where(driven[..., None], policy(window, world), rules)


def run_swarm(policy, world, starts, steps, robot=EPuck(), substeps=10, driven=None):
    """Drive E swarms of robots for `steps` recorded states from `starts` (E, A, 4), the first
    policy.window states under the original rules, then the robots `driven` ((A,) or (E, A) bool,
    default all) under `policy` and the others under the rules (commands). -> Run."""
    E, A, _ = starts.shape
    robots = world.node_kind == ep.AGENT
    driven = np.broadcast_to(True if driven is None else np.asarray(driven, dtype=bool), (E, A))
    # Robots face along their start velocities, their look-ahead points at the starts, and move at
    # their start speed within the wheels' top speed.
    heading = np.arctan2(starts[..., 3], starts[..., 2])
    along = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    pose = np.concatenate([starts[..., :2] - robot.look_ahead * along, heading[..., None]], axis=-1)   # (E, A, 3)
    speed = np.minimum((starts[..., 2:] * along).sum(-1), robot.top_speed)
    nodes = np.zeros((E, steps, len(world.node_kind), 4))          # (E, T, N, 4)
    nodes[:, :, ~robots] = world.context[:, None]
    nodes[:, 0, robots] = np.concatenate([look_ahead_point(pose, robot), speed[..., None] * along], axis=-1)
    poses = np.zeros((E, steps, A, 3))
    poses[:, 0] = pose
    saturated = np.zeros((E, steps, A), dtype=bool)
    for t in range(1, steps):
        if t < policy.window:                                      # the warm-up: everybody under the rules
            u = Rules()(nodes[:, t - 1:t], world)                  # (E, A, 2)
        else:
            u = commands(policy, nodes[:, t - policy.window:t], world, driven)
        pose, velocity, saturated[:, t] = track(pose, u, world.dt, robot, substeps)
        nodes[:, t, robots] = np.concatenate([look_ahead_point(pose, robot), velocity], axis=-1)
        poses[:, t] = pose
    return Run(nodes[:, :, robots], poses, saturated)


# ---- 4b. The rules relabel the clone's own states (DAgger) ---------------------------------------

def relabelled(run, world, meta, window, horizon, every=1, seed=0, source="clone"):
    """DAgger's data (Ross, Gordon and Bagnell, 2011): every `every`-th window of the clone's own
    observed states, from its first own step on, continued from its last state for `horizon` steps by
    the simulator that made the training data (meta, sims.run_from). A model trained on them beside
    the demonstrations sees what the rules do in the states that its own control leads to, which
    the demonstrations seldom hold (a robot brushing the obstacle). -> an episode dict (episodes.py):
    E x L episodes of window + horizon states, episode e's windows first. `source` names whose run
    it is ("original": the rules' own states, DAgger's control with as many windows)."""
    agents = run.states                                            # (E, T, A, 4)
    E, T, A, _ = agents.shape
    if not window < T:
        raise ValueError(f"relabelling: {T} recorded steps; expected more than the window of {window}")
    context = np.broadcast_to(world.context[:, None], (E, T) + world.context.shape[1:])
    nodes = np.concatenate([context, agents], axis=2)              # (E, T, N, 4), context first as in training
    last = np.arange(window, T, every)                             # (L,) each window's last step
    windows = nodes[:, last[:, None] + np.arange(1 - window, 1)]   # (E, L, W, N, 4)
    windows = windows.reshape((E * len(last),) + windows.shape[2:])   # (B, W, N, 4)
    chase = None if world.chase is None else np.repeat(world.chase, len(last), axis=0)   # (B, A, A)
    after = sims.run_from(meta, world.dt, windows[:, -1], world.node_kind, horizon, chase, seed)   # (B, H, N, 4)
    kept = {key: value for key, value in meta.items() if key not in ("seed", "episodes", "steps", "obstacle_contacts")}
    data = {"states": np.concatenate([windows.astype(np.float32), after], axis=1), "node_kind": world.node_kind,
            "edge_type": ep.edge_types(world.node_kind), "dt": np.float64(world.dt),
            "meta": {**kept, "episodes": len(windows), "steps": window + horizon, "agents": A,
                     "relabelled": {"run": source, "episodes": E, "window": window, "horizon": horizon,
                                    "every": every, "seed": seed}}}
    if chase is not None:
        data["chase_graph"] = chase.astype(np.int8)
        if meta.get("graph") == "chase":                           # edges as the model was trained on them
            data = sims.with_chase_graph(data)
    return data


# ---- 5. Behaviour metrics: the clone against the original ---------------------------------------

REACH = 10.0             # the goal is reached when the swarm's centre comes this close (25 cm)

METRICS = (
    # name, what one value is, unit
    ("goal reached", "episode", "share"),
    ("time to goal", "episode that reached it", "time units"),
    ("robot contacts", "episode", "pair-steps"),
    ("contacts en route", "episode", "pair-steps"),
    ("obstacle contacts", "episode", "robot-steps"),
    ("polarisation", "step", "0 to 1"),          # the length of the mean unit heading
    ("nearest neighbour", "robot-step", "units"),
    ("speed", "robot-step", "units / time unit"),
    ("turn rate", "robot-step", "rad / time unit"),
    ("saturated", "robot-step", "share"),
)


# Each robot's own, for comparing the robots of one swarm that different policies drive; a neighbour
# is any robot of the swarm, whoever drives it. The per robot-step ones are METRICS's.
ROBOT_METRICS = (
    ("goal reached", "robot", "share"),                    # the robot itself within REACH of the goal
    ("time to goal", "robot that reached it", "time units"),
    ("robot contacts", "robot", "robot-steps"),           # over the episode, each other robot it touches
    ("obstacle contacts", "robot", "steps"),
    ("distance to centre", "robot-step", "units"),         # from the centre of the whole swarm
) + tuple(metric for metric in METRICS if metric[1] == "robot-step")


def _touching(run, robot):
    """Which pairs of bodies overlap, (E, T, A, A), none with itself."""
    body = run.poses[..., :2]
    return (_distances(body, body) < 2 * robot.body_radius) & ~np.eye(body.shape[2], dtype=bool)


def robot_behaviour(run, world, robot=EPuck(), since=0):
    """Every robot's behaviour metrics, robots on the last axis: {name: (E, A) per robot or (E, T', A)
    per robot-step, as ROBOT_METRICS says; time to goal NaN where the robot never reached it}. The
    per-step ones are taken from step `since` on (the clone's own steps)."""
    pos, vel = run.states[..., :2], run.states[..., 2:]             # (E, T, A, 2)
    T, A = pos.shape[1:3]
    values = {"robot contacts": _touching(run, robot).sum(axis=(1, 3)).astype(float)}
    if world.behaviour != "chaser":
        near = np.linalg.norm(pos - world.goal[:, None, None], axis=-1) < REACH                # (E, T, A)
        values["goal reached"] = near.any(axis=1).astype(float)
        values["time to goal"] = np.where(near.any(axis=1), np.argmax(near, axis=1) * world.dt, np.nan)
    if world.obstacles is not None and world.obstacles.shape[1]:
        body = run.poses[..., :2]
        inside = _distances(body, world.obstacles[:, None]) < world.obstacle_radius + robot.body_radius  # (E, T, A, K)
        values["obstacle contacts"] = inside.sum(axis=(1, 3)).astype(float)
    if A > 1:
        apart = _distances(pos, pos) + np.diag(np.full(A, np.inf))  # (E, T, A, A), none from a robot to itself
        values["nearest neighbour"] = apart.min(axis=-1)[:, since:]
    values["distance to centre"] = np.linalg.norm(pos - pos.mean(axis=2, keepdims=True), axis=-1)[:, since:]
    values["speed"] = np.linalg.norm(vel, axis=-1)[:, since:]
    turn = np.diff(run.poses[..., 2], axis=1)                       # unwrapped headings: (E, T - 1, A)
    values["turn rate"] = (np.abs(turn) / world.dt)[:, max(since - 1, 0):]
    values["saturated"] = run.saturated[:, max(since, 1):].astype(float)
    return values


def behaviour(run, world, robot=EPuck(), since=0):
    """The behaviour metrics of a run as distributions: {name: 1-D array of values, one per what
    METRICS says}. The per-step ones are taken from step `since` on (the clone's own steps)."""
    own = robot_behaviour(run, world, robot, since)
    values = {name: own[name].ravel() for name in ("nearest neighbour", "speed", "turn rate", "saturated")
              if name in own}
    contacts = np.triu(_touching(run, robot), 1).sum(axis=(2, 3))  # each pair once: (E, T)
    values["robot contacts"] = contacts.sum(axis=1).astype(float)
    if "obstacle contacts" in own:
        values["obstacle contacts"] = own["obstacle contacts"].sum(axis=1)
    if world.behaviour != "chaser":
        T = run.states.shape[1]
        near = np.linalg.norm(run.states[..., :2].mean(axis=2) - world.goal[:, None], axis=-1) < REACH  # (E, T)
        reached = near.any(axis=1)
        arrival = np.where(reached, np.argmax(near, axis=1), T)     # (E,)
        values["goal reached"] = reached.astype(float)
        values["time to goal"] = arrival[reached] * world.dt
        # Boids crowd round the goal once there; the contacts on the way say more about flocking.
        values["contacts en route"] = (contacts * (np.arange(T) < arrival[:, None])).sum(axis=1).astype(float)
    vel = run.states[..., 2:]
    heading = vel / np.maximum(np.linalg.norm(vel, axis=-1), 1e-9)[..., None]
    values["polarisation"] = np.linalg.norm(heading.mean(axis=2), axis=-1)[:, since:].ravel()
    return values


def by_group(values, driven):
    """Per-robot values {name: (E, A) or (E, T', A)} split by driven (E, A) bool into (the other robots'
    {name: 1-D values}, the driven robots'); a NaN (a goal never reached) is no value."""
    groups = ({}, {})
    for name, value in values.items():
        mask = np.broadcast_to(driven.reshape(driven.shape[:1] + (1,) * (value.ndim - 2) + driven.shape[1:]),
                               value.shape)
        for group, pick in zip(groups, (~mask, mask)):
            group[name] = value[pick][~np.isnan(value[pick])]
    return groups


def compare(original, clone, metrics=METRICS):
    """Rows (name, unit, original's mean, clone's mean, 1-Wasserstein distance) for every metric of
    `metrics` both have."""
    from scipy.stats import wasserstein_distance
    mean = lambda x: float(x.mean()) if len(x) else math.nan
    rows = []
    for name, _, unit in metrics:
        if name in original and name in clone:
            a, b = original[name], clone[name]
            distance = float(wasserstein_distance(a, b)) if len(a) and len(b) else math.nan
            rows.append((name, unit, mean(a), mean(b), distance))
    return rows


COLUMNS = ("original", "clone", "W1")        # the numbers of compare()'s rows


def format_compare(rows, title, columns=COLUMNS):
    """A table of rows (name, unit, one number for each of `columns`)."""
    width = max(12, *(len(column) + 2 for column in columns))
    lines = [title, f"{'metric':<20}" + "".join(f"{column:>{width}}" for column in columns) + "   unit"]
    for name, unit, *numbers in rows:
        lines.append(f"{name:<20}" + "".join(f"{number:>{width}.3f}" for number in numbers) + f"   {unit}")
    return "\n".join(lines)


# ---- 5b. Could anyone tell? A two-sample test on each robot's behaviour ------------------------

TEST_FEATURES = ("speed", "turn rate", "nearest neighbour", "heading to goal")   # the last for Boids only
TEST_WINDOW = 10                  # steps of one window: its means are one sample
TEST_TABLE = "could anyone tell? robots' 10-step windows, SwarmNet's against the rules'"
TEST_COLUMNS = ("energy", "p-value")
TEST_NOTE = ("could anyone tell: the energy distance between the two groups' 10-step windows of speed, turn rate, "
             "nearest neighbour and heading to goal (0: the same), p from 999 permutations of whole episodes' "
             "groups; the first row is two groups under the rules alone, what chance gives")


def window_features(run, world, since, length=TEST_WINDOW):
    """Each robot's behaviour in consecutive windows of `length` steps from step `since` on: the mean
    of each of TEST_FEATURES over the window, (E, K, A, F); heading to goal is the cosine of the
    angle between the robot's velocity and the direction to the goal."""
    pos, vel = run.states[..., :2], run.states[..., 2:]             # (E, T, A, 2)
    A = pos.shape[2]
    apart = _distances(pos, pos) + np.diag(np.full(A, np.inf))
    turn = np.abs(np.diff(run.poses[..., 2], axis=1, prepend=run.poses[:, :1, :, 2])) / world.dt
    speed = np.linalg.norm(vel, axis=-1)
    columns = [speed, turn, apart.min(axis=-1)]                     # each (E, T, A)
    if world.behaviour != "chaser":
        to_goal = world.goal[:, None, None] - pos
        columns.append((vel * to_goal).sum(-1) / np.maximum(speed * np.linalg.norm(to_goal, axis=-1), 1e-9))
    values = np.stack(columns, axis=-1)[:, max(since, 1):]          # (E, T', A, F)
    E, T, _, F = values.shape
    K = T // length
    return values[:, :K * length].reshape(E, K, length, A, F).mean(axis=2)   # (E, K, A, F)


def episode_blocks(features, driven):
    """Windows grouped into blocks, one per episode and group: (blocks [(n_i, F)], labels (B,) bool,
    True for the driven robots'). features (E, K, A, F), driven (E, A) bool."""
    blocks, labels = [], []
    for episode, robots in zip(features, driven):
        for label in (False, True):
            if (robots == label).any():
                blocks.append(episode[:, robots == label].reshape(-1, features.shape[-1]))
                labels.append(label)
    return blocks, np.array(labels)


def block_distance_sums(X, one_hot, rows):
    """(B, B): the sum of |x_i - x_j| over the windows i of one block and j of another, `rows` rows
    of the (n, n) distances at a time (all at once is 10 GB for 100 episodes of 20 robots)."""
    squared = (X ** 2).sum(-1)
    sums = np.zeros((one_hot.shape[1],) * 2)
    for start in range(0, len(X), rows):
        part = slice(start, start + rows)
        distance = np.sqrt(np.maximum(squared[part, None] + squared[None] - 2 * X[part] @ X.T, 0))   # (rows, n)
        sums += one_hot[part].T @ (distance @ one_hot)
    return sums


def energy_test(blocks, labels, rng, permutations=999, rows=1024):
    """Do the windows of label True come from the same distribution as those of label False?
    -> (energy distance, p-value). The energy distance 2 E|X - Y| - E|X - X'| - E|Y - Y'| (0 when
    the two are the same) of the features scaled to unit variance; the p-value from permuting the
    labels of whole blocks (the windows of one episode are not independent, its blocks are).
    `rows` windows' distances to all the others at a time bound the memory."""
    X = np.concatenate(blocks)
    X = (X - X.mean(axis=0)) / np.maximum(X.std(axis=0), 1e-12)
    owner = np.repeat(np.arange(len(blocks)), [len(b) for b in blocks])
    one_hot = np.eye(len(blocks))[owner]                            # (n, B)
    sums = block_distance_sums(X, one_hot, rows)                    # (B, B): every block pair's total
    counts = one_hot.sum(axis=0)                                    # (B,)

    def energy(assigned):                                           # (P, B) 0/1 -> (P,)
        a, b = assigned, 1 - assigned
        na, nb = a @ counts, b @ counts
        pair = lambda u, v: np.einsum("pi,ij,pj->p", u, sums, v)
        return 2 * pair(a, b) / (na * nb) - pair(a, a) / na ** 2 - pair(b, b) / nb ** 2

    observed = energy(labels[None].astype(float))[0]
    shuffled = rng.permuted(np.tile(labels.astype(float), (permutations, 1)), axis=1)
    return float(observed), float((1 + (energy(shuffled) >= observed - 1e-12).sum()) / (1 + permutations))


def imitation_row(name, features, driven, rng):
    """One TEST_TABLE row: the windows of the robots `driven` (E, A) against the others'."""
    blocks, labels = episode_blocks(features, driven)
    windows = sum(len(b) for b in blocks)
    if not windows or labels.all() or not labels.any():           # episodes too short, or one group only
        return (name, f"{windows} windows", math.nan, math.nan)
    return (name, f"{windows} windows", *energy_test(blocks, labels, rng))


def side_by_side(first, second):
    """Two runs' features (E, K, A, F) as one swarm's, the second's robots marked driven: (features, driven)."""
    features = np.concatenate([first, second], axis=2)
    driven = np.arange(features.shape[2]) >= first.shape[2]
    return features, np.broadcast_to(driven, (len(features), len(driven)))


def clone_imitation_tests(model, rules, world, runs, episodes, agents, steps, seed, substeps=10):
    """TEST_TABLE rows for clone_against_original's runs: first the rules on other starts (seed + 1)
    against the original (what chance alone gives), then each clone against the original."""
    W, rng = model.config.window, np.random.default_rng(seed)
    other_world, other_starts = world_like_training(model, rules, episodes, agents, seed + 1)
    again = window_features(run_swarm(Rules(), other_world, other_starts, steps, substeps=substeps), other_world, W)
    original = window_features(runs["original"], world, W)
    rows = [imitation_row("the rules, other starts", *side_by_side(original, again), rng)]
    for label, run in list(runs.items())[1:]:
        rows.append(imitation_row(label, *side_by_side(original, window_features(run, world, W)), rng))
    return rows


def contact_causes(policy, run, world, robot=EPuck()):
    """Whose fault is an obstacle contact: of the robot-steps after the warm-up with a body inside an
    obstacle (closer to its centre than the two radii), those where the point the policy asked for
    at the step before (the last point plus dt x the command) was itself inside the obstacle (the
    prediction's), and the others (the tracking's): {"contacts", "commanded inside"}."""
    W, (E, T) = policy.window, run.states.shape[:2]
    nodes = np.zeros((E, T, len(world.node_kind), 4))              # (E, T, N, 4), as run_swarm kept them
    nodes[:, :, world.node_kind != ep.AGENT] = world.context[:, None]
    nodes[:, :, world.node_kind == ep.AGENT] = run.states
    body = _distances(run.poses[:, W:, :, :2], world.obstacles[:, None]).min(-1)       # (E, T - W, A)
    asked = np.stack([run.states[:, t - 1, :, :2] + world.dt * policy(nodes[:, t - W:t], world)
                      for t in range(W, T)], axis=1)                                   # (E, T - W, A, 2)
    inside = body < world.obstacle_radius + robot.body_radius
    commanded = _distances(asked, world.obstacles[:, None]).min(-1) < world.obstacle_radius
    return {"contacts": int(inside.sum()), "commanded inside": int((inside & commanded).sum())}


# ---- 6. Pictures ---------------------------------------------------------------------------------

def _draw(ax, run, world, episode, upto, robot, title, driven=None):
    """One episode's robots up to step `upto`; with driven (A,) bool, the robots it marks (SwarmNet's)
    red with dashed traces and the others (the rules') blue, each group in the legend."""
    plt = plots.pyplot()
    colours = plt.get_cmap("tab10")
    if world.behaviour != "chaser":
        for centre in world.obstacles[episode]:
            ax.add_patch(plt.Circle(centre, world.obstacle_radius, color="0.3", alpha=0.6))
        ax.plot(*world.goal[episode], "*", color="gold", mec="k", ms=14)
    for a in range(run.states.shape[2]):
        cloned = driven is not None and driven[a]
        colour = colours(a % 10) if driven is None else ("tab:red" if cloned else "tab:blue")
        ax.plot(*run.states[episode, :upto, a, :2].T, "--" if cloned else "-", color=colour, lw=1, alpha=0.7)
        x, y, heading = run.poses[episode, upto - 1, a]
        ax.add_patch(plt.Circle((x, y), robot.body_radius, fc=colour, ec="k", lw=0.8, zorder=3))
        nose = 1.6 * robot.body_radius * np.array([np.cos(heading), np.sin(heading)])
        ax.plot([x, x + nose[0]], [y, y + nose[1]], "-", color="k", lw=1.2, zorder=4)
    if driven is not None:
        for colour, style, label, group in (("tab:blue", "-", "the rules", ~driven),
                                            ("tab:red", "--", "SwarmNet", driven)):
            if group.any():
                ax.plot([], [], style, marker="o", color=colour, label=label)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)


def plot_episode(runs, world, episode, out, robot=EPuck(), fps=10, driven=None):
    """The robots of one episode under each run {label: Run}, side by side: bodies, headings, traces,
    goal and obstacles; .png for the whole episode, .gif for an animation. driven {label: (E, A) bool}
    marks the robots SwarmNet drove in a run whose others followed the rules (_draw)."""
    driven = driven or {}
    plt = plots.pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter
    labels = list(runs)
    T = runs[labels[0]].states.shape[1]
    every = np.concatenate([world.context[episode, :, :2]]                     # the goal and obstacles, if any
                           + [run.states[episode, :, :, :2].reshape(-1, 2) for run in runs.values()])
    low, high = every.min(axis=0), every.max(axis=0)
    pad = 0.05 * (high - low).max() + world.obstacle_radius + robot.body_radius
    fig, axes = plt.subplots(1, len(labels), figsize=(5.5 * len(labels), 5.5), squeeze=False)

    def frame(t):
        for ax, label in zip(axes[0], labels):
            ax.clear()
            marked = driven[label][episode] if label in driven else None
            _draw(ax, runs[label], world, episode, t, robot, f"{label}, step {t}/{T}", marked)
            ax.set_xlim(low[0] - pad, high[0] + pad)
            ax.set_ylim(low[1] - pad, high[1] + pad)

    if str(out).endswith(".png"):
        frame(T)
        plots.save(fig, out)
    else:
        FuncAnimation(fig, frame, frames=range(1, T + 1)).save(out, writer=PillowWriter(fps=fps))
        plt.close(fig)


def plot_metrics(tables, xlabel, out, title):
    """Each metric's mean for the clone and the original, against swarm size or sensing radius:
    tables {x: rows} with rows from compare()."""
    plt = plots.pyplot()
    xs = list(tables)
    # {x: {metric: (the original's mean, the clone's)}}
    means = {x: {name: (a, b) for name, _, a, b, _ in rows} for x, rows in tables.items()}
    names = [name for name, _, _ in METRICS if name in means[xs[0]]]
    columns = math.ceil(len(names) / 2)
    fig, axes = plt.subplots(2, columns, figsize=(3.2 * columns, 6.0), layout="constrained", squeeze=False)
    positions = np.arange(len(xs))
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    for ax, name in zip(axes.ravel(), names):
        ax.plot(positions, [means[x][name][1] for x in xs], "o-", label="clone")
        ax.plot(positions, [means[x][name][0] for x in xs], "k--", label="original")
        ax.set_xticks(positions, [str(x) for x in xs])
        ax.set_xlabel(xlabel)
        ax.set_title(name, fontsize=10)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    plots.save(fig, out, tight=False)


# ---- 7. Command line -----------------------------------------------------------------------------

def swarm_size(model, agents=None):
    """`agents` (--agents), or the size of the model's training swarms: its data's meta, 5 for a file
    written by hand."""
    meta = model.info.get("data_meta") or {}
    if agents is not None or ep.meta_text(meta, "simulator", None) is None:
        return 5 if agents is None else agents
    size = meta.get("agents", 5)
    if isinstance(size, bool) or not isinstance(size, int) or size < 2:
        raise ValueError(f"the meta of the model's training data: 'agents' is {size!r}; expected a whole number "
                         f">= 2, or --agents")
    return size


def world_like_training(model, behaviour, episodes, agents, seed):
    """make_world with the simulator settings of the model's training data (its meta)."""
    what = "the meta of the model's training data"
    meta = model.info.get("data_meta") or {}
    trained = ep.meta_text(meta, "simulator", None)
    if behaviour is None:
        behaviour = trained or "boids"
    if behaviour not in ("boids", "chaser"):
        raise ValueError(f"--behaviour {behaviour}: expected boids or chaser")
    if trained is not None and trained != behaviour:
        raise ValueError(f"--behaviour {behaviour}: the model was trained on {trained} data; expected "
                         f"--behaviour {trained}, or a model trained on {behaviour}")
    if trained is None:                                            # a file written by hand: the defaults
        return make_world(behaviour, episodes, swarm_size(model, agents), seed)
    _, variant, params, _ = sims.made_by(meta, what)
    agents = swarm_size(model, agents)
    try:
        return make_world(behaviour, episodes, agents, seed, params, variant, meta.get("obstacles"),
                          meta.get("dt", 0.3))
    except ValueError as err:
        raise ValueError(f"a world like the model's training data ({what}, or --agents): {err}") from None


def clone_against_original(model, rules, episodes, agents, steps, seed, command="displacement", radii=(None,),
                           substeps=10, log=print):
    """Both swarms on the same starts: (world, {label: Run}, {label: rows against the original}).
    Labels: "original", then "clone" (radius None) or "clone, radius R"."""
    world, starts = world_like_training(model, rules, episodes, agents, seed)
    clock = time.perf_counter()
    runs = {"original": run_swarm(Rules(), world, starts, steps, substeps=substeps)}
    for radius in radii:
        label = "clone" if radius is None else f"clone, radius {radius:g}"
        runs[label] = run_swarm(Clone(model, command, radius), world, starts, steps, substeps=substeps)
        log(f"  {label}: {episodes} episodes of {len(starts[0])} robots x {steps} steps, "
            f"{time.perf_counter() - clock:.1f}s")
    metrics = {label: behaviour(run, world, since=model.config.window) for label, run in runs.items()}
    return world, runs, {label: compare(metrics["original"], metrics[label]) for label in list(runs)[1:]}


def check_newcomers(augment, replace, agents):
    """Refuse counts of SwarmNet robots that a swarm of `agents` robots cannot take; each message names its flag."""
    if augment and replace:
        raise ValueError(f"--augment {augment} and --replace {replace}: expected one of them, not both")
    if augment < 0:
        raise ValueError(f"--augment {augment}: expected a whole number >= 0 (robots that join the swarm)")
    if not 0 <= replace <= agents:
        raise ValueError(f"--replace {replace}: expected 0 to the swarm's {agents} robots (--agents {agents})")


GROUP_COLUMNS = ("rules' robots", "SwarmNet's", "W1", "W1 all rules")
ROBOTS_TABLE = "each robot, SwarmNet's against the rules'"
SWARM_TABLE = "the swarm against the same starts without SwarmNet"


def beside(rows, reference, columns):
    """compare() rows with `columns` (indices) of the reference rows of the same metric appended."""
    extra = {row[0]: tuple(row[i] for i in columns) for row in reference}
    return [row + extra[row[0]] for row in rows]


def newcomers_against_originals(model, rules, episodes, agents, steps, seed, augment=0, replace=0,
                                command="displacement", substeps=10, log=print):
    """A swarm of N robots under the rules (`agents`, default the training data's) that `augment`
    SwarmNet robots join, or `replace` of which SwarmNet drives, from the closed loop's first step on;
    they are its last robots. Beside it, the N from the same starts without SwarmNet ("original") and,
    for augment, the whole swarm under the rules ("all rules"). -> (world, {label: Run},
    {label: which of its robots SwarmNet drives (E, A)}, {table: (columns, rows)}): ROBOTS_TABLE, each
    robot's metrics in the two groups and W1 between them, beside W1 between the same groups of the
    swarm under the rules (what chance alone makes); SWARM_TABLE, the swarm's against the original's."""
    N = swarm_size(model, agents)
    check_newcomers(augment, replace, N)
    world, starts = world_like_training(model, rules, episodes, N + augment, seed)
    driven = np.broadcast_to(np.arange(N + augment) >= N - replace, starts.shape[:2])
    alone, label = first_robots(world, N), (f"{replace} replaced" if replace else f"{augment} newcomers")
    clock = time.perf_counter()
    runs = {"original": run_swarm(Rules(), alone, starts[:, :N], steps, substeps=substeps),
            label: run_swarm(Clone(model, command), world, starts, steps, substeps=substeps, driven=driven)}
    if augment:
        runs["all rules"] = run_swarm(Rules(), world, starts, steps, substeps=substeps)
    log(f"  {label}: {episodes} episodes of {N + augment} robots x {steps} steps, "
        f"{time.perf_counter() - clock:.1f}s")
    W, reference = model.config.window, runs["all rules" if augment else "original"]
    split = lambda run: by_group(robot_behaviour(run, world, since=W), driven)
    groups = beside(compare(*split(runs[label]), ROBOT_METRICS), compare(*split(reference), ROBOT_METRICS), [4])
    metrics = {name: behaviour(run, alone if name == "original" else world, since=W) for name, run in runs.items()}
    swarm = compare(metrics["original"], metrics[label])
    if augment:
        swarm = beside(swarm, compare(metrics["original"], metrics["all rules"]), [3, 4])
    columns = ("original", label, "W1") + (("all rules", "W1 all rules") if augment else ())
    rng = np.random.default_rng(seed)
    tests = [imitation_row("the rules alone", window_features(reference, alone if replace else world, W), driven, rng),
             imitation_row(label, window_features(runs[label], world, W), driven, rng)]
    driven = {name: driven if name == label else np.zeros((episodes, run.states.shape[2]), dtype=bool)
              for name, run in runs.items()}
    return world, runs, driven, {ROBOTS_TABLE: (GROUP_COLUMNS, groups), SWARM_TABLE: (columns, swarm),
                                 TEST_TABLE: (TEST_COLUMNS, tests)}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="robots.py", description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True, help="a SwarmNet checkpoint trained on boids or chaser data (.npz)")
    parser.add_argument("--behaviour", choices=("boids", "chaser"), help="the original rules (default: the model's)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes, each from its own start (default 20)")
    parser.add_argument("--agents", type=int, nargs="+", help="robots per swarm, a table each (default: the data's)")
    parser.add_argument("--steps", type=int, default=100, help="recorded steps per episode (default 100)")
    parser.add_argument("--radius", type=float, nargs="+",
                        help="decentralised clones, each robot seeing this far (default: centralised only)")
    parser.add_argument("--command", choices=COMMANDS, default="displacement",
                        help="the desired velocity: the predicted change of position / dt (default), or velocity")
    parser.add_argument("--substeps", type=int, default=10, help="control steps per model step (default 10)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the starts (default 1; training data's is 0)")
    parser.add_argument("--out", help="one episode, clone beside original (.png or .gif)")
    parser.add_argument("--episode", type=int, default=0, help="the episode --out draws (default 0)")
    parser.add_argument("--plot", help="the metrics against several --agents or --radius (.png)")
    parser.add_argument("--json", help="write every table to this file (.json)")
    parser.add_argument("--relabel", metavar="FILE",
                        help="DAgger: write every --every-th window of the clone's own states, continued by the "
                             "training data's simulator for the model's longest horizon, as an episode file to "
                             "train on beside the demonstrations (.npz; use other --seed starts than the test's)")
    parser.add_argument("--every", type=int, default=5, help="--relabel: one window in this many steps (default 5)")
    parser.add_argument("--relabel-run", choices=("clone", "original"), default="clone",
                        help="--relabel: whose states to continue: the clone's (DAgger, default) or the original "
                             "rules' own (DAgger's control: as many windows, from the demonstrations' states)")
    mixed = parser.add_mutually_exclusive_group()
    mixed.add_argument("--augment", type=int, metavar="K",
                       help="K SwarmNet robots join each swarm of --agents robots under the rules: each robot's "
                            "metrics by group, and the swarm against the same starts without them (default: none)")
    mixed.add_argument("--replace", type=int, metavar="K",
                       help="SwarmNet drives K of each swarm's --agents robots, the others keep the rules: the same "
                            "tables (default: none)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.command_line = "python robots.py " + " ".join(argv)
    try:
        return run(args)
    except (ValueError, sn.CheckpointError, ep.DatasetError, OSError) as err:
        print(f"robots.py: error: {err}", file=sys.stderr)
        return 2


def _check_flags(args):
    """Refuse, before any work, flags whose values no run can use; each message names its flag."""
    for name, value, low in (("--episodes", args.episodes, 1), ("--steps", args.steps, 2),
                             ("--substeps", args.substeps, 1), ("--seed", args.seed, 0),
                             ("--augment", args.augment, 0), ("--replace", args.replace, 0),
                             ("--every", args.every, 1)):
        if value is not None and value < low:
            raise ValueError(f"{name} {value}: expected a whole number >= {low}")
    if args.agents is not None and min(args.agents) < 2:
        raise ValueError(f"--agents {' '.join(map(str, args.agents))}: expected swarms of 2 robots or more")
    if args.radius is not None and not all(r > 0 for r in args.radius):
        raise ValueError(f"--radius {' '.join(map(str, args.radius))}: expected distances > 0 (arena units)")
    if not 0 <= args.episode < args.episodes:
        raise ValueError(f"--episode {args.episode}: expected 0 to {args.episodes - 1} (--episodes {args.episodes})")
    if args.out is not None:
        sims.check_output(args.out, (".png", ".gif"))
    if args.relabel is not None:
        sims.check_output(args.relabel, (".npz",), "--relabel")
    if args.augment is not None or args.replace is not None:     # --replace against the swarm's size: in run
        flag = "--augment" if args.augment is not None else "--replace"
        for other, value, why in (("--radius", args.radius, "SwarmNet's robots among the rules' see everybody"),
                                  ("--relabel", args.relabel, "--relabel relabels the whole clone's states"),
                                  ("--plot", args.plot, "--plot draws the whole clone against --agents or --radius")):
            if value is not None:
                raise ValueError(f"{other} with {flag}: expected one or the other ({why})")
    if args.plot is not None:
        sims.check_output(args.plot, (".png",), "--plot")
        if len(args.agents or []) < 2 and not args.radius:
            raise ValueError("--plot: expected several --agents, or --radius, to draw the metrics against")


def run(args):
    _check_flags(args)
    model = sn.load_checkpoint(args.model)
    W = model.config.window
    if args.steps <= W:
        raise ValueError(f"--steps {args.steps}: expected more than the model's window of {W} "
                         f"(the first {W} states come from the original rules)")
    if args.augment is not None or args.replace is not None:
        return _mixed_command(args, model)
    return _clone_command(args, model)


def _clone_command(args, model):
    """The clone swarm against the original, at each size and radius."""
    radii = [None] + sorted(args.radius or [], reverse=True)
    sizes = args.agents or [None]
    everything, tests, causes = {}, {}, {}
    for agents in sizes:
        world, runs, tables = clone_against_original(model, args.behaviour, args.episodes, agents, args.steps,
                                                     args.seed, args.command, radii, substeps=args.substeps)
        A = runs["original"].states.shape[2]
        everything[A] = tables
        tests[A] = clone_imitation_tests(model, args.behaviour, world, runs, args.episodes, agents, args.steps,
                                         args.seed, args.substeps)
        swarm = f"{world.behaviour}, {A} robots, {args.episodes} episodes x {args.steps} steps (seed {args.seed})"
        for label, rows in tables.items():
            print(format_compare(rows, f"{swarm}: {label} against the original") + "\n")
        print(format_compare(tests[A], f"{swarm}: {TEST_TABLE}, against the original's", TEST_COLUMNS) + "\n")
        if world.behaviour == "boids" and args.command == "displacement":
            causes[A] = contact_causes(Clone(model, args.command), runs["clone"], world)
            print(f"{swarm}: the clone's {causes[A]['contacts']} obstacle contacts after its warm-up (robot-steps); "
                  f"in {causes[A]['commanded inside']} the point SwarmNet asked for was inside the obstacle\n")
        if args.relabel is not None and agents == sizes[0]:
            _write_relabelled(args, model, runs[args.relabel_run], world)
        if args.out is not None and agents == sizes[0]:
            # The original, the centralised clone and, with --radius, the one that sees least.
            shown = list(runs)[:2] + list(runs)[2:][-1:]
            plot_episode({label: runs[label] for label in shown}, world, args.episode, args.out)
            print(f"wrote {args.out} (episode {args.episode})")
    print("W1: the 1-Wasserstein distance between the clone's and the original's distributions of each metric "
          "(0: the same); per-step metrics from the clone's first own step on")
    print(TEST_NOTE)
    if args.plot is not None:
        if len(sizes) > 1:
            plot_metrics({A: tables["clone"] for A, tables in everything.items()}, "robots", args.plot,
                         "clone against original, by swarm size")
        else:                                                      # one size, several radii (_check_flags)
            by_radius = {"all" if r is None else f"{r:g}": rows for r, rows in zip(radii, tables.values())}
            plot_metrics(by_radius, "sensing radius", args.plot, "decentralised clone against original")
        print(f"wrote {args.plot}")
    _write_json(args, {A: {**{label: (COLUMNS, rows) for label, rows in tables.items()},
                           TEST_TABLE: (TEST_COLUMNS, tests[A])} for A, tables in everything.items()},
                {"obstacle contact causes": {str(A): found for A, found in causes.items()}})
    return 0


def _write_relabelled(args, model, run, world):
    """--relabel: the centralised clone's (or the original's) windows continued by the training data's simulator."""
    W, H = model.config.window, max(model.config.horizons)
    data = relabelled(run, world, model.info.get("data_meta") or {}, W, H, args.every, args.seed, args.relabel_run)
    ep.save(args.relabel, data)
    print(f"wrote {args.relabel}: {len(data['states'])} windows of the {args.relabel_run}'s {W} states, each continued "
          f"{H} steps by {world.behaviour}'s rules (seed {args.seed})\n")


def _mixed_command(args, model):
    """--augment or --replace: SwarmNet's robots among the rules' robots, at each size."""
    augment, replace = args.augment or 0, args.replace or 0
    sizes = [swarm_size(model, agents) for agents in args.agents or [None]]
    for N in sizes:                                                # before any work
        check_newcomers(augment, replace, N)
    everything = {}
    for N in sizes:
        world, runs, driven, everything[N] = newcomers_against_originals(
            model, args.behaviour, args.episodes, N, args.steps, args.seed, augment, replace, args.command,
            args.substeps)
        swarm = f"{N} robots, {replace} driven by SwarmNet" if replace else f"{N} robots + {augment} SwarmNet newcomers"
        for name, (columns, rows) in everything[N].items():
            print(format_compare(rows, f"{world.behaviour}, {swarm}, {args.episodes} episodes x {args.steps} "
                                       f"steps (seed {args.seed}): {name}", columns) + "\n")
        if args.out is not None and N == sizes[0]:
            shown = list(runs)[:2]                                 # the original and SwarmNet's robots among it
            plot_episode({label: runs[label] for label in shown}, world, args.episode, args.out,
                         driven={label: driven[label] for label in shown})
            print(f"wrote {args.out} (episode {args.episode}; SwarmNet's robots red, dashed)")
    print("W1: the 1-Wasserstein distance between two distributions of a metric (0: the same); W1 all rules: the "
          "same between the same robots with the rules driving everybody, what chance alone gives; per-step "
          "metrics from SwarmNet's first own step on")
    print(TEST_NOTE)
    _write_json(args, everything)
    return 0


def _write_json(args, everything, extra=None):
    """--json: every table {swarm size: {table: (columns, rows)}}, each row a dict by column, with the
    command, and `extra`'s keys beside them."""
    if args.json is None:
        return
    tables = {str(A): {name: [dict(zip(("metric", "unit") + tuple(columns), row)) for row in rows]
                       for name, (columns, rows) in named.items()} for A, named in everything.items()}
    with open(args.json, "w") as f:
        json.dump({"command": args.command_line, "model": args.model, "seed": args.seed, "tables": tables,
                   **(extra or {})}, f, indent=1)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    sys.exit(main())
