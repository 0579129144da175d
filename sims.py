"""sims.py: three swarm simulators that make SwarmNet's training data (docs/simulators.md).

    python sims.py boids  --episodes 1000 --agents 5 --obstacles 1 --seed 0 --out boids.npz
    python sims.py social --episodes 1000 --agents 5 --obstacles 1 --seed 0 --out social.npz
    python sims.py chaser --episodes 1000 --agents 5 --seed 0 --out chaser.npz
    python sims.py boids  --variant authors ...                    (the authors' 2019 rules, bugs included)
    python sims.py boids  --perception-noise 1 --motor-noise 2 ...  (a noisy swarm, for SwarmNet+)
    python sims.py show boids.npz --episode 0 --out boids.png      (or .gif for an animation)
    python sims.py stats boids.npz
    python sims.py bench

Every model is vectorised over episodes and agents, updates all agents from one snapshot and
integrates with semi-implicit Euler; each rule is a plain function from states to accelerations,
so that robots.py can use it as a controller. Ours (the default variant) applies the acceleration
limit and keeps agents out of obstacles; `--variant authors` runs the authors' code (section 3b).
"""
import argparse
import contextlib
import dataclasses
import math
import os
import platform
import sys
import secrets
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import episodes as ep

# Shape legend: E episodes, T recorded steps, N nodes (context first, then agents), A agents,
# K obstacles, D state (4: x, y, vx, vy).

# ---- 2. Model parameters ------------------------------------------------------------------------
# Arena units: the arena is [-100, 100]^2, time in seconds, recorded every dt = 0.3 (authors).

@dataclasses.dataclass(frozen=True)
class BoidsParams:
    """Boids with a goal and obstacles; defaults are the authors' (docs/simulators.md)."""
    size: float = 3.0                 # separation acts between agents closer than this
    vision: float = math.inf          # neighbours are the agents closer than this (authors: all)
    max_speed: float = 10.0
    max_acceleration: float = 5.0
    cohesion: float = 0.2
    separation: float = 2.0
    alignment: float = 0.2
    obstacle_avoidance: float = 2.0
    goal_seeking: float = 0.5
    arrive_radius: float = 20.0       # goal seeking slows down linearly inside this distance
    obstacle_radius: float = 8.0
    start_spread: float = 80.0        # start positions U(-80, 80)^2
    start_speed: float = 15.0         # start velocities U(-15, 15)^2, then clipped to max_speed
    goal_spread: float = 40.0         # goal U(-40, 40)^2


@dataclasses.dataclass(frozen=True)
class SocialParams:
    """Helbing, Farkas & Vicsek (2000) in arena units, softer than their SI constants (docs/simulators.md)."""
    radius: float = 3.0               # body radius r_i
    desired_speed: float = 8.0        # v0
    relaxation_time: float = 0.5      # tau
    repulsion: float = 20.0           # A, per unit mass
    repulsion_range: float = 2.0      # B
    body_force: float = 120.0         # k, per unit mass
    friction: float = 5.0             # kappa, per unit mass
    arrive_radius: float = 20.0       # the desired speed falls off linearly inside this distance to the goal
    max_speed: float = 10.0
    max_acceleration: float = 40.0
    max_substep: float = 0.03         # the integrator sub-steps every dt into steps no longer than this
    wall: float = 100.0               # walls at x, y = +-wall
    obstacle_radius: float = 8.0
    start_spread: float = 80.0
    start_speed: float = 2.0
    goal_spread: float = 40.0


@dataclasses.dataclass(frozen=True)
class ChaserParams:
    """The authors' chaser: a = sum over targets of (x_target - x)."""
    targets: int = 1                  # how many agents each agent chases (the ones before it in a random ring)
    circle_radius: float = 20.0
    start_speed: float = 2.0          # start velocities U(-2, 2)^2
    max_speed: float = 10.0
    max_acceleration: float = 10.0


@dataclasses.dataclass(frozen=True)
class Noise:
    """A swarm whose future is uncertain (SwarmNet+'s test bed, docs/simulators.md): N(0, perception^2) errors
    on what each agent sees, drawn afresh every step, and N(0, motor^2) on its acceleration before clipping."""
    perception: float = 0.0
    motor: float = 0.0

    def check(self, flags=False):
        """self, if both spreads are finite numbers >= 0; `flags` names them as the command line does."""
        for name in ("perception", "motor"):
            value = getattr(self, name)
            if not _finite_at_least_zero(value):
                what = f"--{name}-noise {value}" if flags else f"{name} noise = {value!r}"
                raise ValueError(f"{what}: expected a standard deviation, a finite number >= 0")
        return self

    @property
    def on(self):
        return self.perception > 0 or self.motor > 0


@dataclasses.dataclass(frozen=True)
class AuthorsBoidsParams(BoidsParams):
    """Boids as the authors' 2019 code ran them: no acceleration limit (theirs was never applied), walls at +-wall."""
    max_acceleration: float = math.inf
    wall: float = 100.0


@dataclasses.dataclass(frozen=True)
class AuthorsSocialParams:
    """The authors' social model ("Vicsek" in their code) and constants; their tau and limit went unused."""
    radius: float = 3.0               # agent size; an obstacle's interaction radius is radius + obstacle_radius
    repulsion: float = 1.0            # A
    repulsion_range: float = 2.0      # B
    body_force: float = 2.0           # k
    friction: float = 1.0             # kappa
    goal_seeking: float = 1.0         # weight of the Boids "arrive" term
    arrive_radius: float = 20.0
    max_speed: float = 10.0
    max_acceleration: float = math.inf
    wall: float = 100.0               # walls at x, y = +-wall, their distance measured to (+-wall, 0), (0, +-wall)
    obstacle_radius: float = 8.0
    start_spread: float = 80.0
    start_speed: float = 15.0
    goal_spread: float = 40.0


# ---- 3. The rules: current states -> accelerations ----------------------------------------------
# Every rule takes positions and velocities of the agents (E, A, 2), and the context, and returns the
# accelerations (E, A, 2) before clipping. Distances are floored before dividing.

EPS = 1e-6


def _norm(v, floor=EPS):
    """Length of vectors along the last axis, floored so that it can be divided by."""
    return np.maximum(np.sqrt((v * v).sum(-1)), floor)


def clip_norm(v, max_norm):
    """Scale every vector longer than max_norm down to max_norm, keeping its direction."""
    length = _norm(v)[..., None]
    return v * np.minimum(1.0, max_norm / length)


def arrive(pos, vel, goal, max_speed, arrive_radius):
    """Reynolds' 'arrive': the velocity change that heads for the goal, slowing down near it."""
    offset = goal[:, None, :] - pos                              # (E, A, 2)
    dist = _norm(offset)[..., None]                              # (E, A, 1)
    target_speed = max_speed * np.minimum(1.0, dist / arrive_radius)
    return target_speed * offset / dist - vel


def _pairwise(pos):
    """offset[e, i, j] = x_j - x_i and its length, with i's own entry masked out."""
    offset = pos[:, None, :, :] - pos[:, :, None, :]             # (E, A, A, 2)
    dist = _norm(offset)                                         # (E, A, A)
    other = ~np.eye(pos.shape[1], dtype=bool)                    # (A, A)
    return offset, dist, other


def boids_acceleration(pos, vel, goal, obstacles, p=BoidsParams()):
    """Boids' steering: 0.2 cohesion + 2 separation + 0.2 alignment + 2 avoidance + 0.5 goal seeking.
    pos, vel (E, A, 2); goal (E, 2); obstacles (E, K, 2) -> acceleration (E, A, 2)."""
    acc = _flocking(pos, vel, goal, p)
    if obstacles.shape[1]:
        acc += p.obstacle_avoidance * obstacle_avoidance(pos, vel, obstacles, p)
    return acc


def _flocking(pos, vel, goal, p):
    """Every Boids term but obstacle avoidance (the variants differ only there): (E, A, 2)."""
    offset, dist, other = _pairwise(pos)
    neighbour = other & (dist < p.vision)                        # (E, A, A)
    count = np.maximum(neighbour.sum(-1), 1)[..., None]          # (E, A, 1)
    has_neighbours = neighbour.any(-1)[..., None]
    # cohesion: mean neighbour position - x; alignment: mean neighbour velocity - v.
    cohesion = np.where(has_neighbours, (neighbour[..., None] * offset).sum(2) / count, 0.0)
    mean_velocity = (neighbour[..., None] * vel[:, None, :, :]).sum(2) / count
    alignment = np.where(has_neighbours, mean_velocity - vel, 0.0)
    # separation: sum of (x - x_j) / d^2 over neighbours closer than `size`.
    close = neighbour & (dist < p.size)
    d = np.maximum(dist, 0.01)
    separation = -(close[..., None] * offset / (d * d)[..., None]).sum(2)
    return (p.cohesion * cohesion + p.separation * separation + p.alignment * alignment
            + p.goal_seeking * arrive(pos, vel, goal, p.max_speed, p.arrive_radius))


def obstacle_avoidance(pos, vel, obstacles, p=BoidsParams()):
    """Steer around obstacles: the authors' turn from the nearest one in front, plus a brake and a stand-off push
    that a turn within the acceleration limit lacks (docs/simulators.md). obstacles (E, K, 2) -> (E, A, 2)."""
    centre_dist, away = _from_obstacles(pos, obstacles)          # (E, A, K), (E, A, K, 2)
    surface_dist = centre_dist - p.obstacle_radius
    standoff = (away * (2 * p.max_acceleration * np.clip(1 - surface_dist / p.size, 0, 1))[..., None]).sum(2)

    speed = _norm(vel)[..., None]                                # (E, A, 1)
    heading = vel / speed                                        # (E, A, 2)
    cos = (heading[:, :, None, :] * -away).sum(-1)               # (E, A, K)
    cos, centre_dist, surface_dist, towards = _nearest_ahead(surface_dist, cos > 0, cos, centre_dist, surface_dist,
                                                             -away)   # (E, A), towards (E, A, 2)
    sin = np.sqrt(np.maximum(0.0, 1.0 - cos * cos))
    ray_gap = centre_dist * sin - p.obstacle_radius              # closest approach of the ray to the surface
    on_course = (cos > 0) & (ray_gap < p.size)
    # Sideways, away from the centre; head-on (sin = 0) has no side, so turn left.
    side = heading * cos[..., None] - towards
    left = np.stack([-heading[..., 1], heading[..., 0]], axis=-1)
    side = np.where(sin[..., None] > 1e-3, side / np.maximum(sin, 1e-3)[..., None], left)
    turn = side * ((p.size - ray_gap) ** 2 / np.maximum(surface_dist, p.size))[..., None]
    approach = speed[..., 0] * cos                               # speed towards the centre
    brake = -towards * (approach * approach / (2 * np.maximum(surface_dist, 0.5)))[..., None]
    return np.where(on_course[..., None], turn + brake, 0.0) + standoff


def _from_obstacles(pos, obstacles):
    """From every obstacle centre (E, K, 2) to every agent (E, A, 2): distances (E, A, K), unit vectors (E, A, K, 2)."""
    to_agent = pos[:, :, None, :] - obstacles[:, None, :, :]     # (E, A, K, 2)
    dist = _norm(to_agent)                                       # (E, A, K)
    return dist, to_agent / dist[..., None]


def _nearest_ahead(dist, ahead, *arrays):
    """Each of `arrays` (E, A, K[, 2]) at every agent's nearest obstacle by `dist` of those `ahead`: (E, A[, 2])."""
    nearest = np.argmin(np.where(ahead, dist, np.inf), axis=2)[..., None]   # (E, A, 1)
    return [np.take_along_axis(a, nearest[(...,) + (None,) * (a.ndim - 3)], axis=2)[:, :, 0] for a in arrays]


def social_force_acceleration(pos, vel, goal, obstacles, p=SocialParams()):
    """Helbing's social force per unit mass: driving (v0 e - v) / tau towards the goal, and _contact with every
    other agent, obstacle and wall. pos, vel (E, A, 2); goal (E, 2); obstacles (E, K, 2) -> (E, A, 2)."""
    acc = arrive(pos, vel, goal, p.desired_speed, p.arrive_radius) / p.relaxation_time + _agent_contacts(pos, vel, p)
    still = -vel[:, :, None, :]                                  # velocity relative to an obstacle or a wall
    if obstacles.shape[1]:
        centre_dist, away = _from_obstacles(pos, obstacles)
        acc += _contact(away, p.radius - (centre_dist - p.obstacle_radius), still, p).sum(2)
    wall_dist, _, normals = _walls(pos, p.wall)
    return acc + _contact(normals, p.radius - wall_dist, still, p).sum(2)


def _agent_contacts(pos, vel, p):
    """_contact of every agent with every other, touching at r_ij = 2r, summed: (E, A, 2)."""
    offset, dist, other = _pairwise(pos)
    away = -offset / dist[..., None]                             # n_ij, from j to i  (E, A, A, 2)
    sliding = vel[:, None, :, :] - vel[:, :, None, :]            # v_j - v_i          (E, A, A, 2)
    return (other[..., None] * _contact(away, 2 * p.radius - dist, sliding, p)).sum(2)


def _contact(away, overlap, relative_velocity, p):
    """Helbing's interaction along unit normals `away` (..., 2) for overlaps r - d (...)."""
    touching = np.maximum(overlap, 0.0)[..., None]
    tangent = np.stack([-away[..., 1], away[..., 0]], axis=-1)
    slide = (relative_velocity * tangent).sum(-1, keepdims=True)
    push = p.repulsion * np.exp(np.minimum(overlap / p.repulsion_range, 50.0))[..., None] + p.body_force * touching
    return push * away + p.friction * touching * slide * tangent


def _walls(pos, wall):
    """The walls at x, y = +-wall as every agent (E, A, 2) sees them: distances to the walls and to their
    anchor points (+-wall, 0), (0, +-wall), (E, A, 4) each, and the walls' inward normals (E, A, 4, 2)."""
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    from_anchor = pos[:, :, None, :] + wall * normals            # (E, A, 4, 2)
    return (from_anchor * normals).sum(-1), _norm(from_anchor), np.broadcast_to(normals, from_anchor.shape)


def chaser_acceleration(pos, chase):
    """Each agent accelerates towards its targets: a_i = sum over targets j of (x_j - x_i).
    pos (E, A, 2); chase (E, A, A), chase[e, j, i] = 1 when i chases j (src -> dst) -> (E, A, 2)."""
    offset = pos[:, :, None, :] - pos[:, None, :, :]             # x_j - x_i at [e, j, i]  (E, A, A, 2)
    return (chase[..., None] * offset).sum(1)


# ---- 3b. The authors' 2019 rules (`--variant authors`) -------------------------------------------
# As siyuzhou/Swarms ran them at commit 261d914, bugs included (docs/simulators.md), for data like the paper's.

def authors_obstacle_avoidance(pos, vel, obstacles, p=AuthorsBoidsParams()):
    """The authors' avoidance, walls included (docs/simulators.md): a turn from the nearest obstacle in front. (E, A, 2)"""
    centre_dist, from_obstacle = _from_obstacles(pos, obstacles)   # (E, A, K), (E, A, K, 2)
    wall_dist, _, normals = _walls(pos, p.wall)                  # (E, A, 4), (E, A, 4, 2)
    # Walls first, then spheres: the authors' list order, which decides exact ties.
    dist = np.concatenate([wall_dist, np.maximum(centre_dist - p.obstacle_radius, 0.1)], axis=2)  # (E, A, 4+K)
    away = np.concatenate([normals, from_obstacle], axis=2)      # (E, A, 4+K, 2)
    radius = np.broadcast_to(np.concatenate([np.zeros(4), np.full(obstacles.shape[1], p.obstacle_radius)]), dist.shape)
    in_front = (-away * vel[:, :, None, :]).sum(-1) > 0          # (E, A, 4+K)
    dist, ahead, radius, towards = _nearest_ahead(dist, in_front, dist, in_front, radius, -away)  # (E, A); o (E, A, 2)
    heading = vel / _norm(vel)[..., None]
    sin = np.abs(heading[..., 0] * towards[..., 1] - heading[..., 1] * towards[..., 0])
    normal_distance = (dist + radius) * sin - radius
    cos = np.sqrt(np.maximum(0.0, 1.0 - sin * sin))
    turn = heading * cos[..., None] - towards
    turn = turn / _norm(turn)[..., None] * ((p.size - normal_distance) ** 2 / np.maximum(dist, p.size))[..., None]
    return np.where((ahead & (normal_distance < p.size))[..., None], turn, 0.0)


def authors_boids_acceleration(pos, vel, goal, obstacles, p=AuthorsBoidsParams()):
    """The authors' Boids: our flocking terms (the same in their code) + their avoidance. (E, A, 2)"""
    return _flocking(pos, vel, goal, p) + p.obstacle_avoidance * authors_obstacle_avoidance(pos, vel, obstacles, p)


def authors_social_acceleration(pos, vel, goal, obstacles, p=AuthorsSocialParams()):
    """The authors' social model: the goal term and _contact with every other agent, obstacle and wall, a wall's
    distance measured to its anchor point (their bug; docs/simulators.md). (E, A, 2)"""
    acc = p.goal_seeking * arrive(pos, vel, goal, p.max_speed, p.arrive_radius) + _agent_contacts(pos, vel, p)
    still = -vel[:, :, None, :]
    centre_dist, away = _from_obstacles(pos, obstacles)
    acc += _contact(away, p.radius + p.obstacle_radius - centre_dist, still, p).sum(2)
    _, anchor_dist, normals = _walls(pos, p.wall)
    return acc + _contact(normals, p.radius - anchor_dist, still, p).sum(2)


# ---- 4. Integration -----------------------------------------------------------------------------

def integrate(pos, vel, acc, dt, max_speed, max_acceleration):
    """Semi-implicit Euler with limits: clip a, v += a*dt, clip v, x += v*dt. Returns (pos, vel)."""
    vel = clip_norm(vel + clip_norm(acc, max_acceleration) * dt, max_speed)
    return pos + vel * dt, vel


def keep_out_of_obstacles(pos, vel, obstacles, radius):
    """Solid obstacles: put an agent that ended inside one back on its surface, minus its inward speed.
    -> (pos, vel, how many agent-obstacle contacts there were)."""
    contacts = 0
    for k in range(obstacles.shape[1]):                          # K is small; agents are vectorised
        out = pos - obstacles[:, None, k, :]                     # (E, A, 2)
        dist = _norm(out)[..., None]
        inside = dist < radius
        contacts += int(inside.sum())
        normal = out / dist
        inward = np.minimum((vel * normal).sum(-1, keepdims=True), 0.0)
        pos = np.where(inside, obstacles[:, None, k, :] + normal * radius, pos)
        vel = np.where(inside, vel - inward * normal, vel)
    return pos, vel, contacts


# ---- 5. Episodes --------------------------------------------------------------------------------
# Random numbers come in blocks of BLOCK episodes, block b from Generator([seed, b]); so episode i of
# a seed is the same whatever the number of episodes, the chunking or the number of workers.

BLOCK = 1024
MODELS = {"boids": BoidsParams, "social": SocialParams, "chaser": ChaserParams}
# The parameter class of each model in each variant: ours (the default), or the authors' 2019 code.
VARIANTS = {"ours": MODELS,
            "authors": {"boids": AuthorsBoidsParams, "social": AuthorsSocialParams, "chaser": ChaserParams}}


def _block_draws(model, p, agents, obstacles, seed, block, variant="ours"):
    """Initial conditions of the BLOCK episodes of block `block`, as a dict of arrays (BLOCK, ...)."""
    rng = np.random.default_rng([seed, block])
    shape = (BLOCK, agents, 2)
    if model == "chaser":
        angle = rng.uniform(0, 2 * np.pi, (BLOCK, agents))
        pos = p.circle_radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        vel = rng.uniform(-p.start_speed, p.start_speed, shape)
        chase = np.zeros((BLOCK, agents, agents), dtype=np.int8)          # [target, chaser]
        episode = np.arange(BLOCK)[:, None]
        if variant == "authors":
            # Theirs: targets drawn from the others, so some agent may be chased by nobody.
            keys = rng.random((BLOCK, agents, agents))                    # [episode, chaser, candidate]
            keys[:, np.arange(agents), np.arange(agents)] = np.inf        # never itself
            targets = np.argsort(keys, axis=2)[:, :, :p.targets]          # (BLOCK, A, targets)
            chase[episode[:, :, None], targets, np.arange(agents)[None, :, None]] = 1
        else:
            # A random ring (the authors' unused chasers_edges): nobody chases itself, everybody is chased.
            ring = np.argsort(rng.random((BLOCK, agents)), axis=1)        # (BLOCK, A): agent at each place
            for back in range(1, p.targets + 1):
                chase[episode, np.roll(ring, back, axis=1), ring] = 1
        return {"pos": pos, "vel": clip_norm(vel, p.max_speed), "chase": chase}
    pos = rng.uniform(-p.start_spread, p.start_spread, shape)
    vel = clip_norm(rng.uniform(-p.start_speed, p.start_speed, shape), p.max_speed)
    goal = rng.uniform(-p.goal_spread, p.goal_spread, (BLOCK, 2))
    if variant == "authors":     # as their random_obstacle: no redraw of bodies that overlap
        return {"pos": pos, "vel": vel, "goal": goal,
                "obstacles": _authors_obstacles(rng, pos.mean(axis=1), goal, obstacles, p.obstacle_radius)}
    # An agent that starts inside an obstacle (or in touch with it) starts on its edge instead.
    margin = p.size if model == "boids" else p.radius
    obstacle_pos = _obstacles_on_the_way(rng, pos.mean(axis=1), goal, obstacles, p.obstacle_radius, 4 * margin)
    if model == "social":   # bodies must not start overlapping each other or an obstacle
        _move_apart(rng, pos, p.start_spread, 2 * p.radius + 1.0, obstacle_pos, p.obstacle_radius + p.radius + 1.0)
    pos, vel, _ = keep_out_of_obstacles(pos, vel, obstacle_pos, p.obstacle_radius + margin)
    return {"pos": pos, "vel": vel, "goal": goal, "obstacles": obstacle_pos}


def _obstacles_on_the_way(rng, flock, goal, count, radius, gap):
    """Obstacle centres (E, K, 2) between the flock's centre and the goal, as the authors placed them;
    one closer than `gap` to another is redrawn in a region that widens with every attempt."""
    E = len(goal)
    along = flock - goal                                          # (E, 2)
    length = _norm(along)
    unit = along / length[:, None]
    side = np.stack([-unit[:, 1], unit[:, 0]], axis=-1)
    centres = np.zeros((E, count, 2))
    for k in range(count):
        todo = np.ones(E, dtype=bool)
        for attempt in range(1000):
            n, widen = int(todo.sum()), 1 + attempt / 10
            far = np.maximum(length[todo] - radius, 2 + radius) + (widen - 1) * 2 * radius
            a = rng.uniform(2 + radius, far, n)
            s = rng.uniform(-2 * radius * widen, 2 * radius * widen, n)
            centres[todo, k] = goal[todo] + a[:, None] * unit[todo] + s[:, None] * side[todo]
            if k == 0:
                break
            closest = _norm(centres[:, :k] - centres[:, k:k + 1]).min(axis=1)   # (E,)
            todo = closest < 2 * radius + gap
            if not todo.any():
                break
    return centres


def _move_apart(rng, pos, spread, gap, obstacles, clearance):
    """Redraw start positions (E, A, 2), in place and agent by agent (memory grows with E * A), until every
    pair is `gap` apart and every agent `clearance` from every obstacle centre (E, K, 2)."""
    for i in range(pos.shape[1]):
        todo = np.arange(len(pos))                                 # episodes whose agent i may be too close
        for _ in range(10_000):
            me = pos[todo, i:i + 1]                                # (E', 1, 2)
            close = ((((pos[todo, :i] - me) ** 2).sum(-1) < gap * gap).any(axis=1)
                     | (((obstacles[todo] - me) ** 2).sum(-1) < clearance * clearance).any(axis=1))
            todo = todo[close]
            if not len(todo):
                break
            pos[todo, i] = rng.uniform(-spread, spread, (len(todo), 2))
        else:
            raise ValueError(f"agents = {pos.shape[1]}: could not place agent {i} at least {gap} from the "
                             f"others and clear of the obstacles; expected fewer agents or obstacles, or a "
                             f"larger start_spread")


def _authors_obstacles(rng, flock, goal, count, radius):
    """The authors' random_obstacle, `count` times, each on its own (two may overlap): centres
    (E, K, 2) along the segment from the goal to the flock's centre and U(-2r, 2r) sideways."""
    along = flock - goal                                          # (E, 2)
    length = np.sqrt((along ** 2).sum(-1))                        # (E,)
    unit = along / np.maximum(length, EPS)[:, None]
    side = np.stack([unit[:, 1], -unit[:, 0]], axis=-1)           # their rotation's second axis
    low, high = 2 + radius, length[:, None] - radius
    a = low + (high - low) * rng.random((len(goal), count))      # (E, K); uniform() refuses high < low
    s = rng.uniform(-2 * radius, 2 * radius, (len(goal), count))
    return goal[:, None] + a[..., None] * unit[:, None] + s[..., None] * side[:, None]


def _blocks(start, stop):
    """(block, lo, hi) for every block that episodes start..stop-1 fall in: theirs are its rows lo:hi."""
    return [(block, max(start - block * BLOCK, 0), min(stop - block * BLOCK, BLOCK))
            for block in range(start // BLOCK, (stop - 1) // BLOCK + 1)]


def _initial_conditions(model, p, agents, obstacles, seed, start, stop, variant="ours"):
    """Initial conditions of episodes start..stop-1, cut from their blocks."""
    parts = []
    for block, lo, hi in _blocks(start, stop):
        draws = _block_draws(model, p, agents, obstacles, seed, block, variant)
        parts.append({key: value[lo:hi] for key, value in draws.items()})
    return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}


def _substeps(p, dt):
    """Integration steps per recorded step: more than one only for our social force, which is stiff."""
    return math.ceil(dt / p.max_substep - 1e-9) if hasattr(p, "max_substep") else 1


RULES = {("ours", "boids"): boids_acceleration, ("ours", "social"): social_force_acceleration,
         ("authors", "boids"): authors_boids_acceleration, ("authors", "social"): authors_social_acceleration}


def _perceived(rule, pos, vel, context, seen, sigma, normal):
    """The rule's accelerations when every agent sees its own copy of the world, the others' states and the `seen`
    context plus N(0, sigma^2). pos, vel (E, A, 2); context {name: (E, ...)} -> (E, A, 2)."""
    E, A, _ = pos.shape
    me = np.arange(A)
    copies = lambda x: np.repeat(x[:, None], A, axis=1)           # (E, A observers, ...)
    flat = lambda x: x.reshape((E * A,) + x.shape[2:])
    seen_pos = copies(pos) + sigma * normal((E, A, A, 2))          # (E, observer, agent, 2)
    seen_vel = copies(vel) + sigma * normal((E, A, A, 2))
    seen_pos[:, me, me], seen_vel[:, me, me] = pos, vel            # itself, exactly
    world = {name: copies(value) + (sigma * normal((E, A) + value.shape[1:]) if name in seen else 0)
             for name, value in context.items()}
    acc = rule(flat(seen_pos), flat(seen_vel), {name: flat(value) for name, value in world.items()})
    return acc.reshape(E, A, A, 2)[:, me, me]                      # (E, A, 2)


def _acceleration(model, variant, p, pos, vel, init, noise, normal):
    """Every agent's acceleration under `model`'s rule, through its perceptual noise and with its
    motor noise; normal(shape) draws standard normal numbers."""
    if model == "chaser":
        rule = lambda pos, vel, c: chaser_acceleration(pos, c["chase"])
        context, seen = {"chase": init["chase"]}, ()
    else:
        rule = lambda pos, vel, c: RULES[variant, model](pos, vel, c["goal"], c["obstacles"], p)
        context, seen = {"goal": init["goal"], "obstacles": init["obstacles"]}, ("goal", "obstacles")
    if noise.perception > 0:
        acc = _perceived(rule, pos, vel, context, seen, noise.perception, normal)
    else:
        acc = rule(pos, vel, context)
    if noise.motor > 0:
        acc = acc + noise.motor * normal(acc.shape)
    return acc


def _run(model, p, pos, vel, init, steps, dt, variant, noise=Noise(), normal=None, skip_first=False):
    """Integrate from pos, vel (E, A, 2) and record `steps` states: (record (E, T, A, 4), contacts).
    The first recorded state is the start, or with skip_first the state one step after it."""
    record = np.empty((len(pos), steps, pos.shape[1], 4))          # (E, T, A, 4)
    contacts = 0
    substeps = _substeps(p, dt)
    solid = variant == "ours" and model != "chaser"
    for t in range(-int(skip_first), steps):
        if t >= 0:
            record[:, t, :, :2], record[:, t, :, 2:] = pos, vel
        if t == steps - 1:
            break
        for _ in range(substeps):
            acc = _acceleration(model, variant, p, pos, vel, init, noise, normal)
            pos, vel = integrate(pos, vel, acc, dt / substeps, p.max_speed, p.max_acceleration)
            if solid:
                pos, vel, hits = keep_out_of_obstacles(pos, vel, init["obstacles"], p.obstacle_radius)
                contacts += hits
    return record, contacts


def _block_normals(seed, start, stop):
    """normal(shape): standard normal numbers for episodes start..stop-1, drawn for whole blocks (block b's from
    Generator([seed, b, 1])) and cut, so that an episode's noise is the same whatever the chunking."""
    cuts = [(np.random.default_rng([seed, block, 1]), lo, hi) for block, lo, hi in _blocks(start, stop)]

    def normal(shape):
        return np.concatenate([rng.standard_normal((BLOCK,) + tuple(shape[1:]))[lo:hi] for rng, lo, hi in cuts])
    return normal


def _simulate_chunk(model, p, agents, obstacles, steps, dt, seed, start, stop, variant="ours", noise=Noise()):
    """Simulate episodes start..stop-1: (agent states (E, T, A, 4), initial conditions, contacts)."""
    init = _initial_conditions(model, p, agents, obstacles, seed, start, stop, variant)
    normal = _block_normals(seed, start, stop) if noise.on else None
    # The authors' Boids and social model recorded their first state after one update.
    skip_first = variant == "authors" and model != "chaser"
    record, contacts = _run(model, p, init["pos"], init["vel"], init, steps, dt, variant, noise, normal, skip_first)
    return record, init, contacts


def _finite_at_least_zero(value):
    """Whether `value` is a real number (not a bool), finite and >= 0."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0


def _check_whole(name, value, low, high=math.inf):
    """Refuse `value` unless it is a whole number from `low` to `high`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        span = f">= {low}" if high == math.inf else f"from {low} to {high}"
        raise ValueError(f"{name} = {value!r}: expected a whole number {span}")


# Parameters that divide or bound something, and so must be > 0.
POSITIVE = ("max_speed", "max_acceleration", "obstacle_radius", "arrive_radius", "relaxation_time", "repulsion_range",
            "max_substep", "radius", "wall")


def _check_params(params):
    """Every parameter a finite number >= 0 (or unbounded where its default is), the POSITIVE ones
    > 0, and the chaser's targets a whole number."""
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        if not (_finite_at_least_zero(value) or value == field.default == math.inf):
            raise ValueError(f"{field.name} = {value!r}: expected a finite number >= 0")
        if field.name in POSITIVE and value <= 0:
            raise ValueError(f"{field.name} = {value}: expected a number > 0")
    if isinstance(params, ChaserParams):
        _check_whole("targets", params.targets, 1)


def _check_arguments(model, episodes, agents, obstacles, steps, dt, seed, params, workers, variant, chunk, noise):
    """Fail at once, with what was wrong and what was expected, before any work is done."""
    for name, value, known in (("variant", variant, VARIANTS), ("model", model, MODELS)):
        if value not in known:
            raise ValueError(f"{name} '{value}': expected one of {', '.join(known)}")
    for name, value, low in (("episodes", episodes, 1), ("agents", agents, 2), ("obstacles", obstacles, 0),
                             ("steps", steps, 2), ("seed", seed, 0), ("workers", workers, 1), ("chunk", chunk, 1)):
        _check_whole(name, value, low)
    if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and 0 < dt <= MAX_DT):
        raise ValueError(f"dt = {dt!r}: expected the seconds between recorded steps, in (0, {MAX_DT:g}]")
    if model == "chaser" and obstacles:
        raise ValueError(f"obstacles = {obstacles}: the chaser model has no obstacles; expected 0")
    expected = VARIANTS[variant][model]
    if type(params) is not expected:
        raise ValueError(f"params: expected a {expected.__name__} for model '{model}' ({variant} variant), "
                         f"found {type(params).__name__}")
    _check_params(params)
    if model == "chaser":
        _check_whole("targets", params.targets, 1, agents - 1)
    if not isinstance(noise, Noise):
        raise ValueError(f"noise: expected a sims.Noise, found {type(noise).__name__}")
    noise.check()
    if _substeps(params, dt) > MAX_SUBSTEPS:
        raise ValueError(f"max_substep = {params.max_substep}: {_substeps(params, dt):,} sub-steps per "
                         f"recorded step of {dt} s; expected at most {MAX_SUBSTEPS:,} (max_substep >= "
                         f"{dt / MAX_SUBSTEPS:.2g})")
    if model == "social" and variant == "ours":
        density = agents * math.pi * (params.radius + 0.5) ** 2 / (2 * params.start_spread) ** 2
        if density > MAX_START_DENSITY:
            raise ValueError(f"agents = {agents}: that many bodies of radius {params.radius} would cover "
                             f"{density:.0%} of the start square (+-{params.start_spread}); expected at most "
                             f"{MAX_START_DENSITY:.0%}, so that they can start apart (fewer agents, or a "
                             f"larger start_spread)")
    need, states = _memory_needed(model, episodes, agents, obstacles, steps, workers, chunk)
    if need > MEMORY_SHARE * ep.machine_memory():
        raise ValueError(f"{episodes:,} episodes x {steps:,} steps x {agents} agents would need about "
                         f"{need / 2**30:,.1f} GiB of memory ({states / 2**30:,.1f} GiB for the states "
                         f"alone); this machine has {ep.machine_memory() / 2**30:,.1f} GiB: ask for fewer "
                         f"episodes or steps, or make the file in parts")


MAX_DT = 10.0              # seconds between recorded steps
MAX_SUBSTEPS = 1000        # integration steps per recorded step
MAX_START_DENSITY = 0.35   # share of the start square that social-force bodies (plus a margin) may cover
MEMORY_SHARE = 0.8         # of the machine's memory, the most a simulation may plan to use
CHUNK_BYTES = 256 << 20    # the most one chunk's pairwise temporaries may take


def _chunk_episodes(agents, chunk, copies=1):
    """Episodes per chunk: `chunk`, fewer for large swarms and for `copies` worlds per episode, so that
    a chunk's (E, A, A, 2) temporaries (about ten live at once, float64) stay within CHUNK_BYTES."""
    return max(1, min(chunk, CHUNK_BYTES // (10 * agents * agents * 2 * 8)) // copies)


def _memory_needed(model, episodes, agents, obstacles, steps, workers, chunk):
    """(bytes a simulation needs, bytes of its states array): the float32 states, plus for every
    worker one chunk's float64 record and pairwise temporaries and one block of initial draws."""
    nodes = agents + (0 if model == "chaser" else 1 + obstacles)
    states = episodes * steps * nodes * 4 * 4
    per_chunk = _chunk_episodes(agents, chunk)
    working = per_chunk * (steps * agents * 4 * 8 + 10 * agents * agents * 2 * 8) + BLOCK * agents * agents * 8
    return states + episodes * agents * agents * (model == "chaser") + workers * working, states


def simulate(model, episodes, agents=5, obstacles=None, steps=None, dt=0.3, seed=0, params=None,
             workers=1, chunk=2048, progress=None, variant="ours", noise=Noise()):
    """Generate `episodes` episodes of `model` as an episode dict (the file format, episodes.py).

    obstacles defaults to 1 (chaser 0), steps to the authors' 60 (chaser 50), params to the
    defaults of `variant` ("ours" or "authors", VARIANTS). The result is bit-identical for any
    chunk and any number of workers; progress(done, total) is called after every chunk."""
    if params is None and model in MODELS and variant in VARIANTS:
        params = VARIANTS[variant][model]()
    steps = (50 if model == "chaser" else 60) if steps is None else steps
    obstacles = (0 if model == "chaser" else 1) if obstacles is None else obstacles
    _check_arguments(model, episodes, agents, obstacles, steps, dt, seed, params, workers, variant, chunk, noise)
    context = 0 if model == "chaser" else 1 + obstacles
    states = np.zeros((episodes, steps, context + agents, 4), dtype=np.float32)   # (E, T, N, 4)
    extra = {"chase_graph": np.zeros((episodes, agents, agents), dtype=np.int8)} if model == "chaser" else {}
    # With perception noise every agent has its own copy of the world.
    chunk = _chunk_episodes(agents, chunk, agents if noise.perception > 0 else 1)
    starts = range(0, episodes, chunk)
    jobs = [(model, params, agents, obstacles, steps, dt, seed, s, min(s + chunk, episodes), variant, noise)
            for s in starts]
    contacts = 0
    with contextlib.ExitStack() as stack:                         # a pool of processes for several workers
        run_all = stack.enter_context(ProcessPoolExecutor(max_workers=workers)).map if workers > 1 else map
        for start, (record, init, hits) in zip(starts, run_all(_simulate_chunk, *zip(*jobs))):
            stop = start + len(record)
            states[start:stop, :, context:] = record
            if model == "chaser":
                extra["chase_graph"][start:stop] = init["chase"]
            else:
                states[start:stop, :, 0, :2] = init["goal"][:, None, :]
                states[start:stop, :, 1:context, :2] = init["obstacles"][:, None, :, :]
            contacts += hits
            if progress:
                progress(stop, episodes)
    node_kind = np.array([ep.GOAL] * (context > 0) + [ep.OBSTACLE] * obstacles + [ep.AGENT] * agents, dtype=np.int8)
    meta = _recorded_meta(model, variant, params, episodes, agents, obstacles, steps, dt, seed, noise, contacts)
    return {"states": states, "node_kind": node_kind, "edge_type": ep.edge_types(node_kind), "dt": np.float64(dt),
            "meta": meta, **extra}


def with_chase_graph(data):
    """A chaser file whose edges are each episode's true chase graph, as the authors' SwarmNet was
    given it: an agent -> agent edge from every target to its chaser, (E, N, N), and no other."""
    if "chase_graph" not in data:
        raise ValueError("the chase graph: expected a chaser file (with 'chase_graph'); this file has none")
    edges = np.where(np.asarray(data["chase_graph"]) == 1, ep.AGENT_EDGE, ep.NO_EDGE).astype(np.int8)
    return {**data, "edge_type": edges, "meta": {**(data.get("meta") or {}), "graph": "chase"}}


def _recorded_meta(model, variant, params, episodes, agents, obstacles, steps, dt, seed, noise, contacts):
    """What simulate() writes into meta: everything that made the episodes, and the versions."""
    meta = {"simulator": model, "variant": variant, "format_version": ep.FORMAT_VERSION,
            "params": dataclasses.asdict(params), "substeps": _substeps(params, dt),
            "episodes": episodes, "agents": agents, "obstacles": obstacles, "steps": steps, "dt": dt, "seed": seed,
            "versions": {"python": platform.python_version(), "numpy": np.__version__}}
    if noise.on:
        meta["noise"] = dataclasses.asdict(noise)
    if variant == "ours" and model != "chaser":
        meta["obstacle_contacts"] = contacts                      # solid-surface projections
    return meta


def made_by(meta, what="meta"):
    """(simulator, variant, params, noise) that made a file, from its meta, each checked as
    simulate() checks them; ValueError naming `what` (the meta's name to the user) otherwise."""
    def refuse(found, expected):
        raise ValueError(f"{what}: {found}; expected {expected} (files made by sims.py have it)")
    if not isinstance(meta, dict):
        refuse(f"a {type(meta).__name__}", "a JSON object")
    simulator, variant = meta.get("simulator"), meta.get("variant", "ours")
    for key, value, known in (("simulator", simulator, MODELS), ("variant", variant, VARIANTS)):
        if not isinstance(value, str) or value not in known:
            refuse(f"'{key}' is {value!r}", f"one of {', '.join(known)}")
    kind, given, noise = VARIANTS[variant][simulator], meta.get("params"), meta.get("noise", {})
    names = [f.name for f in dataclasses.fields(kind)]
    if not isinstance(given, dict) or not set(given) <= set(names):
        found = (f"'params' is {given!r}" if not isinstance(given, dict)
                 else f"'params' has {sorted(set(given) - set(names))[0]!r}")
        refuse(found, f"a JSON object of {simulator}'s parameters ({', '.join(names)})")
    if not isinstance(noise, dict) or not set(noise) <= {"perception", "motor"}:
        refuse(f"'noise' is {noise!r}", "a JSON object of 'perception' and 'motor'")
    try:
        params, noise = kind(**given), Noise(**noise).check()
        _check_params(params)
    except ValueError as err:
        refuse(f"its {err}", "what sims.py accepts")
    return simulator, variant, params, noise


def run_from(meta, dt, states, node_kind, steps, chase=None, seed=0, noise=None):
    """The simulator that made a file (made_by(meta)) run on from each of B states (B, N, 4) of nodes
    `node_kind` (N,), with the context where it is and, for a chaser, each start's chase graph
    chase (B, A, A). -> the `steps` states after each start (B, steps, N, 4), float32."""
    model, variant, params, recorded = made_by(meta, "running on needs the file's simulator: its meta")
    noise = recorded if noise is None else noise
    states = np.asarray(states, dtype=np.float64)
    kinds = np.asarray(node_kind)
    if states.ndim != 3 or states.shape[1:] != (len(kinds), 4):
        raise ValueError(f"running on: states of shape {states.shape}; expected (B, {len(kinds)}, 4), "
                         "a state of every node")
    _check_whole("steps", steps, 1)
    _check_whole("seed", seed, 0)
    agents = np.flatnonzero(kinds == ep.AGENT)
    if model == "chaser":
        if chase is None or np.shape(chase) != (len(states), len(agents), len(agents)):
            raise ValueError(f"a chaser runs on with each start's chase graph: expected chase of shape "
                             f"({len(states)}, {len(agents)}, {len(agents)}), not {np.shape(chase)}")
        init = {"chase": np.asarray(chase)}
    else:
        init = {"goal": states[:, kinds == ep.GOAL, :2][:, 0], "obstacles": states[:, kinds == ep.OBSTACLE, :2]}
    rng = np.random.default_rng(seed)
    # The state after the start is the first step of a run that records steps + 1 states.
    record, _ = _run(model, params, states[:, agents, :2], states[:, agents, 2:], init, steps + 1,
                     float(dt), variant, noise, rng.standard_normal)
    out = np.repeat(states[:, None], steps, axis=1)                # (B, steps, N, 4): context as it is
    out[:, :, agents] = record[:, 1:]
    return out.astype(np.float32)


def continuations(data, episode, start, steps, samples, seed=0, noise=None):
    """`samples` runs of the file's own simulator (made_by) from the recorded state of `episode` at
    step `start`, each with its own noise: the true distribution of that episode's futures.
    -> (samples, steps, N, 4) from the step after `start`. `noise` (Noise) overrides the file's."""
    states = np.asarray(data["states"])
    E, T, N, _ = states.shape
    for name, value, low, high in (("episode", episode, 0, E - 1), ("start", start, 0, T - 1),
                                   ("samples", samples, 1, math.inf)):
        _check_whole(name, value, low, high)
    repeat = lambda x: np.repeat(np.asarray(x)[None], samples, axis=0)
    chase = repeat(data["chase_graph"][episode]) if "chase_graph" in data else None
    return run_from(data.get("meta") or {}, data["dt"], repeat(states[episode, start]),
                    ep.episode_kinds(data, episode), steps, chase, seed, noise)


# ---- 6. Pictures --------------------------------------------------------------------------------

def draw_episode(ax, data, episode, upto=None):
    """Draw one episode's agent trajectories (lines, a dot at the start, an arrow at the end), the
    goal (star) and the obstacles (circles) on a Matplotlib axes. `upto` cuts the episode at a step."""
    import matplotlib.pyplot as plt
    states = data["states"][episode]                              # (T, N, 4)
    T = len(states) if upto is None else upto
    colours = plt.get_cmap("tab10")
    for i, node in enumerate(np.flatnonzero(ep.episode_kinds(data, episode) == ep.AGENT)):
        path = states[:T, node, :2]
        c = colours(i % 10)
        ax.plot(path[:, 0], path[:, 1], "-", color=c, lw=1.5)
        ax.plot(path[0, 0], path[0, 1], "o", color=c, ms=4)
        if T >= 2:
            ax.annotate("", path[-1], path[-2], arrowprops=dict(arrowstyle="->", color=c, lw=1.5))
    draw_context(ax, data, episode, T - 1)


def draw_context(ax, data, episode, step=0):
    """Draw an episode's goal (a star) and obstacles (circles) as they are at `step`."""
    import matplotlib.pyplot as plt
    states = data["states"][episode]                              # (T, N, 4)
    kinds = ep.episode_kinds(data, episode)
    radius = ep.meta_param(data["meta"], "obstacle_radius", 1.0)       # 1 where meta does not say
    for node in np.flatnonzero(kinds == ep.OBSTACLE):
        ax.add_patch(plt.Circle(states[step, node, :2], radius, color="0.3", alpha=0.6))
    for node in np.flatnonzero(kinds == ep.GOAL):
        ax.plot(*states[step, node, :2], "*", color="gold", mec="k", ms=14)
    ax.set(aspect="equal", xlabel="x", ylabel="y")


def show(data, episode, out, fps=10):
    """Write a picture of one episode: .png for the trajectories, .gif for an animation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    E = len(data["states"])
    if not 0 <= episode < E:
        raise ValueError(f"episode {episode}: expected 0 to {E - 1} (the file has {E} episodes)")
    check_output(out, (".png", ".gif"))
    states = data["states"][episode]
    low, high = states[..., :2].min(axis=(0, 1)), states[..., :2].max(axis=(0, 1))
    pad = 0.08 * (high - low).max() + ep.meta_param(data["meta"], "obstacle_radius", 1.0)
    title = f"{ep.meta_text(data['meta'], 'simulator', 'episodes')}: episode {episode}"
    fig, ax = plt.subplots(figsize=(6, 6))

    def frame(t):
        ax.clear()
        draw_episode(ax, data, episode, upto=t)
        ax.set(xlim=(low[0] - pad, high[0] + pad), ylim=(low[1] - pad, high[1] + pad),
               title=f"{title}, step {t}/{len(states)}" if t < len(states) else title)

    if str(out).endswith(".png"):
        frame(len(states))
        fig.savefig(out, dpi=110, bbox_inches="tight")
    else:
        FuncAnimation(fig, frame, frames=range(2, len(states) + 1)).save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)


# ---- 7. Statistics and speed --------------------------------------------------------------------

def describe(data, max_acceleration=5.0):
    """What a data set's agents do, as numbers: {name: value}, shares over agent-steps. 'Inside' an
    obstacle is 0.001 inside its radius, since float32 storage puts agents on a surface a hair inside."""
    E, T = data["states"].shape[:2]
    kinds = ep.episode_kinds(data, 0)                             # the first episode's layout, taken for all
    agents = data["states"][:, :, kinds == ep.AGENT].astype(np.float64)          # (E, T, A, 4)
    max_speed, radius = ep.meta_param(data["meta"], "max_speed"), ep.meta_param(data["meta"], "obstacle_radius")
    speed = np.sqrt((agents[..., 2:] ** 2).sum(-1))                          # (E, T, A)
    change = np.sqrt((np.diff(agents[..., 2:], axis=1) ** 2).sum(-1)) / data["dt"]
    stats = {"episodes": E, "steps": T, "agents": int((kinds == ep.AGENT).sum()),
             f"share of agent-steps with |dv|/dt above {max_acceleration:g}":
                 float((change > max_acceleration * (1 + 1e-4)).mean()),
             "99th percentile of |dv|/dt": float(np.percentile(change, 99)),
             "mean speed": float(speed.mean())}
    if max_speed is not None:
        stats[f"share of agent-steps at the speed cap ({max_speed:g})"] = float((speed > max_speed * (1 - 1e-5)).mean())
    obstacles = data["states"][:, 0, kinds == ep.OBSTACLE, :2].astype(np.float64)   # (E, K, 2)
    if obstacles.shape[1] and radius is not None:
        gap = np.sqrt(((agents[:, :, :, None, :2] - obstacles[:, None, None]) ** 2).sum(-1)).min(-1)  # (E, T, A)
        inside = gap < radius - 1e-3
        stats["share of agent-steps inside an obstacle"] = float(inside.mean())
        stats["share of episodes with an agent inside an obstacle"] = float(inside.any(axis=(1, 2)).mean())
        stats["closest approach to an obstacle's centre"] = float(gap.min())
    goal = data["states"][:, 0, kinds == ep.GOAL, :2].astype(np.float64)         # (E, 1, 2)
    if goal.shape[1]:
        distance = np.sqrt(((agents[..., :2] - goal[:, None]) ** 2).sum(-1)).mean(axis=(0, 2))   # (T,)
        stats["mean distance to the goal, first recorded step"] = float(distance[0])
        stats["mean distance to the goal, last recorded step"] = float(distance[-1])
    return stats


def bench(episodes=2000, seconds=2.0, out=None):
    """Print simulator throughput in agent-steps per second for every model (5 agents, 1 obstacle)."""
    out = sys.stdout if out is None else out     # the current stdout, not the one at import time
    print(f"{'model':8} {'episodes':>9} {'agents':>6} {'steps':>5} {'seconds':>8} {'agent-steps/s':>14}", file=out)
    for model in MODELS:
        runs, start = 0, time.perf_counter()
        while runs == 0 or time.perf_counter() - start < seconds:
            data = simulate(model, episodes, agents=5, seed=runs)
            runs += 1
        elapsed = time.perf_counter() - start
        E, T, _, _ = data["states"].shape
        rate = runs * E * (T - 1) * 5 / elapsed
        print(f"{model:8} {runs * E:9d} {5:6d} {T:5d} {elapsed:8.2f} {rate:14,.0f}", file=out)


# ---- 8. Command line ----------------------------------------------------------------------------

def _parse_settings(model, settings, variant):
    """--set NAME=VALUE pairs -> the model's params dataclass (of the variant)."""
    cls, values = VARIANTS[variant][model], {}
    names = {f.name: f.type for f in dataclasses.fields(cls)}
    for item in settings:
        name, sep, text = item.partition("=")
        if not sep or name not in names:
            raise ValueError(f"--set {item}: expected NAME=VALUE with NAME one of {', '.join(names)}")
        try:
            values[name] = int(text) if names[name] is int else float(text)
        except ValueError:
            raise ValueError(f"--set {item}: '{text}' is not a number") from None
    return cls(**values)


def check_output(path, suffixes, flag="--out"):
    """Fail before any work if `path` (the value of `flag`) has the wrong suffix, is a folder, or
    cannot be written, by creating (and removing) a file beside it: permissions alone miss
    read-only mounts, quotas, root."""
    if not str(path).endswith(suffixes):
        raise ValueError(f"{flag} {path}: expected a file name ending in {' or '.join(suffixes)}")
    if os.path.isdir(path):
        raise ValueError(f"{flag} {path}: is a folder; expected a file name in a folder")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    probe = os.path.join(folder, f"{ep.PARTIAL}{os.getpid()}-probe-{secrets.token_hex(4)}.npz")
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        os.unlink(probe)
    except OSError as err:
        raise ValueError(f"{flag} {path}: the folder {folder} cannot be written ({err.strerror or err})") from None


def _add_generate_command(sub, model):
    """The sub-command that generates `model`'s episodes, run by run()."""
    gen = sub.add_parser(model, help=f"generate {model} episodes")
    chaser = model == "chaser"
    for flag, kind, default, text in (
            ("--episodes", int, 1000, "number of episodes"), ("--agents", int, 5, "agents per episode"),
            ("--obstacles", int, 0 if chaser else 1, "obstacles per episode"),
            ("--steps", int, 50 if chaser else 60, "recorded steps per episode, the start included"),
            ("--dt", float, 0.3, "seconds between recorded steps"), ("--seed", int, 0, "random seed"),
            ("--workers", int, 1, "parallel processes, the same file")):
        gen.add_argument(flag, type=kind, default=default, help=f"{text} (default %(default)s)")
    gen.add_argument("--variant", choices=sorted(VARIANTS), default="ours",
                     help="ours (default), or authors: the authors' 2019 rules, bugs included")
    for kind, text in (("perception", "on what each agent sees of the others, goal and obstacles (default 0)"),
                       ("motor", "on every agent's acceleration (arena units / s^2; default 0)")):
        gen.add_argument(f"--{kind}-noise", type=float, default=0.0, metavar="SIGMA", help=f"N(0, SIGMA^2) {text}")
    gen.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="change a model parameter, e.g. --set max_speed=12 (repeatable)")
    if chaser:
        gen.add_argument("--graph", choices=("all", "chase"), default="all",
                         help="the episodes' edges: every agent pair (default), or each episode's true chase graph, "
                              "target -> chaser, as the paper's SwarmNet was given it")
    gen.add_argument("--out", required=True, help="output file, .npz")
    gen.set_defaults(run=run)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="Every model parameter can be set with --set NAME=VALUE; "
                                            "see the *Params classes in sims.py for names and defaults.")
    sub = parser.add_subparsers(dest="command", required=True)
    for model in MODELS:
        _add_generate_command(sub, model)
    show_cmd = sub.add_parser("show", help="draw one episode of a file")
    show_cmd.add_argument("file", help="an episode file (.npz)")
    show_cmd.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    show_cmd.add_argument("--out", required=True, help="output picture: .png, or .gif for an animation")
    show_cmd.set_defaults(run=_show_command)
    stats_cmd = sub.add_parser("stats", help="what a file's agents do: accelerations, speeds, obstacles, goal")
    stats_cmd.add_argument("file", help="an episode file (.npz)")
    stats_cmd.add_argument("--max-acceleration", type=float, default=5.0, help="count |dv|/dt above it (default 5)")
    stats_cmd.set_defaults(run=_stats_command)
    bench_cmd = sub.add_parser("bench", help="print simulator throughput (agent-steps per second)")
    bench_cmd.add_argument("--episodes", type=int, default=2000, help="episodes per run (default 2000)")
    bench_cmd.set_defaults(run=lambda args: bench(args.episodes))
    args = parser.parse_args(argv)
    try:
        args.run(args)
    except (ValueError, OSError) as err:           # ep.DatasetError is a ValueError
        print(f"sims.py {args.command}: error: {err}", file=sys.stderr)
        return 2
    return 0


def _show_command(args):
    """sims.py show: draw one episode of a file."""
    check_output(args.out, (".png", ".gif"))      # before the file is read
    show(ep.load(args.file), args.episode, args.out)
    print(f"wrote {args.out}")


def _stats_command(args):
    """sims.py stats: the file's simulator and what describe() finds in it."""
    data = ep.load(args.file)
    print(f"{args.file}: {ep.meta_text(data['meta'], 'simulator', 'episodes')}, "
          f"{ep.meta_text(data['meta'], 'variant', 'unknown')} variant")
    for name, value in describe(data, args.max_acceleration).items():
        print(f"  {name:55} {value:.4g}" if isinstance(value, float) else f"  {name:55} {value}")


def run(args):
    """Generate a data set from the command line, with progress on stderr and a summary line."""
    check_output(args.out, (".npz",))
    params = _parse_settings(args.command, args.set, args.variant)
    noise = Noise(args.perception_noise, args.motor_noise).check(flags=True)
    start = last = time.perf_counter()

    def progress(done, total):
        nonlocal last
        now = time.perf_counter()
        if now - last > 1.0 or done == total:
            last, elapsed = now, now - start
            print(f"  {done:,}/{total:,} episodes, {elapsed:.1f} s, about "
                  f"{elapsed * (total - done) / done:.0f} s left", file=sys.stderr, flush=True)

    data = simulate(args.command, args.episodes, args.agents, args.obstacles, args.steps, args.dt,
                    args.seed, params, workers=args.workers, progress=progress, variant=args.variant,
                    noise=noise)
    if getattr(args, "graph", "all") == "chase":
        data = with_chase_graph(data)
    ep.save(args.out, data)
    noisy = f", perception noise {noise.perception:g}, motor noise {noise.motor:g}" if noise.on else ""
    noisy += ", the chase graph as edges" if getattr(args, "graph", "all") == "chase" else ""
    print(f"{args.command} ({args.variant} variant): {args.episodes:,} episodes x {args.steps} steps x "
          f"{args.agents} agents ({args.obstacles} obstacle{'' if args.obstacles == 1 else 's'}){noisy} -> "
          f"{args.out}, {os.path.getsize(args.out) / 2**20:.1f} MiB, {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    sys.exit(main())
