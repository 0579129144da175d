"""evaluation.py: how good a trained model's predictions are, in numbers.

The paper's table (`evaluate`: SwarmNet against copy-last-state and constant velocity, in our and
the authors' metric conventions), the mean over several trainings, where the error comes from,
the error against swarm size, rollouts of whole episodes with how they pass the obstacles (and how
often they go through one, beside the truth), and an episode with its obstacle moved.
"""
import time

import numpy as np

import episodes as ep
import paper
import sims
import swarmnet as sn


def baseline_predictions(window, horizon, dt):
    """The two baselines every table shows, window (B, W, N, 4) -> (B, P, N, 4) each:
    copy-last-state, and constant velocity (positions move on at the last velocity)."""
    last = window[:, -1:]                                          # (B, 1, N, 4)
    copy = np.repeat(last, horizon, axis=1)                        # (B, P, N, 4)
    ahead = (np.arange(1, horizon + 1) * dt)[None, :, None, None]  # (1, P, 1, 1)
    constant = copy.copy()
    constant[..., :2] += ahead * last[..., 2:]
    return copy, constant


# Every model is measured on the same windows, those with at least the paper's 7 states before
# the first predicted step, whatever its own window (a Markovian model reads only the last of
# them), and the authors' convention divides by the change inside those 7 states. With the
# model's own window instead, a Markovian model's "input window" has no change in it at all.
REFERENCE_WINDOW = 7


def _rollouts(model, states, shapes, episodes, horizon, batch):
    """Batch by batch, the `horizon`-step rollouts of every window of `episodes`: yields
    (graph, history (B, H, N, 4), future (B, P, N, 4), predictions (B, P, A, 4)), the history
    being the H = max(W, REFERENCE_WINDOW) states before the first predicted step, of which the
    model reads the last W. Windows of one swarm shape share a batch whatever their edges. No
    model (None): the same windows, predictions None."""
    W = REFERENCE_WINDOW if model is None else model.config.window
    H = max(W, REFERENCE_WINDOW)
    index = sn.window_index(np.unique(episodes), states.shape[1], H, horizon)
    for graph, rows in sn.shape_batches(shapes, index, batch):
        history, future = sn.gather(states, rows, H, horizon)
        predictions = None if model is None else sn.rollout_forward(
            history[:, H - W:], model.params, model.config, graph, model.scales, horizon,
            future[:, :, graph.context], keep=False)[0]
        yield graph, history, future, predictions


METHODS = (("swarmnet", "SwarmNet"), ("copy_last", "copy last state"), ("constant_velocity", "constant velocity"))


def evaluate(model, data, episodes, horizons=(5, 40), batch=256):
    """The paper's table on `episodes`: normalised MSE of SwarmNet and both baselines per horizon,
    in two conventions (README, "Two metrics"), over every window of every episode:

    ours     the rollout's mean squared error over the agents' four state components, averaged
             over the P predicted steps, divided by b, the mean squared one-step change of the
             agents' true states (all four components, every step) in the same episodes.
    authors  the authors' evaluation code, which made the paper's Table I: the squared error over
             all N nodes (goal and obstacles included: SwarmNet is given them, so their error is
             0), divided by b_authors, the mean squared one-step change inside the input windows
             of the evaluated windows (6 changes each: REFERENCE_WINDOW, the paper's 7 states,
             whatever the model's own window), over all N nodes. A P-step evaluation uses windows
             starting at 0 .. T - 7 - P only, so b_authors depends on P.

    Returns {"episodes": n, "horizons": {P: {"windows": k, "ours": {method: figure, "skip": b},
    "authors": {method: figure, "skip": b_authors}}}} with methods swarmnet, copy_last and
    constant_velocity; without a model (None), only the baselines.
    """
    kinematic = model is not None and model.config.readout == "kinematic"
    if kinematic and not np.isclose(float(data["dt"]), model.scales.dt):
        raise ValueError(f"the model moves positions by dt x velocity with the dt of its training data, "
                         f"{model.scales.dt}; these episodes have dt {float(data['dt'])}")
    states = np.asarray(data["states"], dtype=np.float32)
    episodes = np.asarray(episodes)
    skip = sn.measure_scales(data, episodes).skip
    shapes = sn.shape_groups(data)
    history = REFERENCE_WINDOW if model is None else max(model.config.window, REFERENCE_WINDOW)
    table = {"episodes": len(episodes), "horizons": {}}
    for horizon in horizons:
        if states.shape[1] < history + horizon:
            raise ValueError(f"a {horizon}-step evaluation needs episodes of at least "
                             f"{history + horizon} steps; these have {states.shape[1]}")
        errors = _horizon_errors(model, states, shapes, episodes, horizon, batch, float(data["dt"]))
        agent_error, node_error, agent_count, node_count, windows, skip_authors = errors
        table["horizons"][horizon] = {
            "windows": windows,
            "ours": {**{name: e / max(agent_count, 1) / skip for name, e in agent_error.items()}, "skip": skip},
            "authors": {**{name: e / max(node_count, 1) / skip_authors for name, e in node_error.items()},
                        "skip": skip_authors}}
    return table


def _horizon_errors(model, states, shapes, episodes, horizon, batch, dt):
    """evaluate()'s sums at one horizon: (squared errors over the agents {method: sum}, ... over
    every node, the agents' and the nodes' value counts, windows, b_authors)."""
    methods = [name for name, _ in METHODS if model is not None or name != "swarmnet"]
    agent_error, node_error = dict.fromkeys(methods, 0.0), dict.fromkeys(methods, 0.0)
    agent_count = node_count = windows = 0
    input_change = input_count = 0.0
    for graph, window, future, predictions in _rollouts(model, states, shapes, episodes, horizon, batch):
        truth = future.astype(np.float64)                              # (B, P, N, 4)
        given = future.copy()                                          # SwarmNet is given the context
        if predictions is not None:
            given[:, :, graph.agents] = predictions
        guesses = dict(zip(("swarmnet", "copy_last", "constant_velocity"),
                           (given, *baseline_predictions(window, horizon, dt))))
        for name in methods:
            error = (guesses[name] - truth) ** 2                       # (B, P, N, 4)
            agent_error[name] += float(error[:, :, graph.agents].sum())
            node_error[name] += float(error.sum())
        agent_count += future[:, :, graph.agents].size
        node_count += truth.size
        change = np.diff(window[:, -REFERENCE_WINDOW:].astype(np.float64), axis=1)   # (B, 6, N, 4)
        input_change += float(np.vdot(change, change))
        input_count += change.size
        windows += len(window)
    return agent_error, node_error, agent_count, node_count, windows, max(input_change / max(input_count, 1), 1e-12)


def combine_tables(tables):
    """Tables of several models on the same episodes (e.g. one per training seed) -> one table
    whose figures are the means, with the sample standard deviation beside each SwarmNet figure
    ("swarmnet_std", ddof 1) and "models": how many."""
    if len({t["episodes"] for t in tables}) != 1 or len({tuple(t["horizons"]) for t in tables}) != 1:
        raise ValueError("tables to combine must come from the same episodes and horizons")
    combined = {"episodes": tables[0]["episodes"], "models": len(tables), "horizons": {}}
    for horizon, first in tables[0]["horizons"].items():
        row = {"windows": first["windows"]}
        for convention in ("ours", "authors"):
            values = {key: [t["horizons"][horizon][convention][key] for t in tables] for key in first[convention]}
            row[convention] = {key: float(np.mean(v)) for key, v in values.items()}
            row[convention]["swarmnet_std"] = float(np.std(values["swarmnet"], ddof=1)) if len(tables) > 1 else 0.0
        combined["horizons"][horizon] = row
    return combined


# The paper's Table I, SwarmNet with context, in the authors' convention on the authors' data.
PAPER = {simulator: paper.swarmnet_table1(simulator) for simulator in paper.TABLE1["swarmnet"]}
PAPER_BOIDS = PAPER["boids"]


def paper_reference(data):
    """The paper's figures for data of the same kind: a file of the authors' variant of a model
    with the paper's agents (5) and obstacles (Boids and social 1, chaser 0); else None."""
    meta = data.get("meta") or {}
    model = ep.meta_text(meta, "simulator", None)
    if ep.meta_text(meta, "variant", None) == "authors" and model in PAPER and meta.get("agents") == 5 \
            and meta.get("obstacles") == (0 if model == "chaser" else 1):
        return PAPER[model]
    return None


def format_table(table, paper=None, paper_label="paper (Table I)", model_label="SwarmNet"):
    """The evaluation table as text: one row per method, a column per horizon in each convention.
    `paper` ({P: figure}) is printed in the authors' columns only, where it belongs; the trained
    model's row is called `model_label`."""
    horizons = list(table["horizons"])
    rows = [table["horizons"][h] for h in horizons]
    spread = "models" in table and table["models"] > 1
    width = 17 if spread else 11
    block = width * len(horizons)
    lines = [f"normalised MSE on {table['episodes']} held-out episodes"
             + (f", mean ± standard deviation over {table['models']} models" if spread else ""),
             " " * 26 + "ours".center(block) + "   " + "authors'".center(block),
             f"{'method':26}" + "".join(f"{f'{h} steps':>{width}}" for h in horizons) + "   "
             + "".join(f"{f'{h} steps':>{width}}" for h in horizons)]

    def cell(row, convention, name):
        value = row[convention][name]
        std = row[convention].get(name + "_std")
        return f"{value:{width - 8}.4f}±{std:<7.4f}" if spread and std is not None else f"{value:{width}.4f}"

    for name, label in METHODS:
        label = model_label if name == "swarmnet" else label
        lines.append(f"{label:26}" + "".join(cell(r, "ours", name) for r in rows) + "   "
                     + "".join(cell(r, "authors", name) for r in rows))
    if paper:
        lines.append(f"{paper_label:26}" + " " * block + "   "
                     + "".join(f"{paper[h]:{width}.4f}" if h in paper else " " * width for h in horizons))
    lines.append(f"{'b, the natural skip':26}" + "".join(f"{r['ours']['skip']:{width}.4f}" for r in rows) + "   "
                 + "".join(f"{r['authors']['skip']:{width}.4f}" for r in rows))
    lines.append("ours: agents only; b = the agents' mean squared one-step change over the whole episodes")
    lines.append("authors': all nodes; b = the mean squared one-step change inside the evaluated input windows "
                 "(the paper's convention)")
    return "\n".join(lines)


def error_breakdown(model, data, episodes, horizon, batch=256):
    """Where the normalised MSE of `horizon`-step rollouts on `episodes` comes from.

    Returns {"horizon", "windows", "swarmnet" (the figure evaluate() gives), "at_step" {s: the error
    at step s alone}, "by_component" {x, y, vx, vy}, "worst_tenth" (the share of the total error in
    the worst tenth of windows), "by_obstacle_approach" (a list, empty without obstacles: the
    windows in quarters by how close an agent comes to an obstacle's centre, truth or input),
    "by_turn" (the windows in quarters by the truth's hardest turn, the largest |dv| / dt of an
    agent over the P steps from the last input state), each quarter with its windows' mean error,
    their error at step 1 alone and their share of the total, "by_speed" (every agent's first
    predicted step in quarters by its speed in the last input state: _speed_quarters),
    "inside_obstacles" {"predicted", "truth"}: the windows' agent-steps inside an obstacle}.
    """
    states, episodes = np.asarray(data["states"], dtype=np.float32), np.asarray(episodes)
    T, W = states.shape[1], max(model.config.window, REFERENCE_WINDOW)
    if T < W + horizon:
        raise ValueError(f"a {horizon}-step breakdown needs episodes of at least {W + horizon} steps; these have {T}")
    skip, dt = sn.measure_scales(data, episodes).skip, float(data["dt"])
    at_step, by_component, per_window, first, approach, turn, agents = np.zeros(horizon), np.zeros(4), [], [], [], [], []
    radius, inside = ep.meta_param(data["meta"], "obstacle_radius", 1.0), {"predicted": 0, "truth": 0}
    for graph, window, future, predictions in _rollouts(model, states, sn.shape_groups(data), episodes, horizon, batch):
        error = (predictions - future[:, :, graph.agents]).astype(np.float64) ** 2 / skip   # (B, P, A, 4)
        at_step += error.mean(axis=(2, 3)).sum(axis=0)
        by_component += error.mean(axis=(1, 2)).sum(axis=0)
        per_window.append(error.mean(axis=(1, 2, 3)))                                       # (B,)
        first.append(error[:, 0].mean(axis=(1, 2)))                                         # (B,)
        seen = np.concatenate([window, future], axis=1)                                     # (B, W+P, N, 4)
        gaps = seen[:, :, graph.agents, None, :2] - seen[:, :, None, graph.obstacles, :2]   # (B, W+P, A, O, 2)
        approach.append(np.sqrt((gaps ** 2).sum(-1)).min(axis=(1, 2, 3), initial=np.inf))   # (B,)
        velocities = seen[:, W - 1:, graph.agents, 2:].astype(np.float64)                   # (B, 1+P, A, 2)
        turn.append(np.sqrt((np.diff(velocities, axis=1) ** 2).sum(-1)).max(axis=(1, 2)) / dt)   # (B,)
        changes = [velocities[:, 1] - velocities[:, 0], predictions[:, 0, :, 2:] - velocities[:, 0]]   # (B, A, 2) each
        agents.append(np.stack([np.sqrt((v ** 2).sum(-1)) for v in [velocities[:, 0]] + changes]
                               + [error[:, 0].mean(-1)], axis=-1).reshape(-1, 4))                   # (B*A, 4)
        obstacles = future[:, :, graph.obstacles, :2]                                       # (B, P, K, 2)
        for name, paths in (("predicted", predictions[..., :2]), ("truth", future[:, :, graph.agents, :2])):
            inside[name] += obstacle_crossings(paths, obstacles, radius)["agent_steps"]
    per_window, first, approach = np.concatenate(per_window), np.concatenate(first), np.concatenate(approach)
    n = len(per_window)
    worst = np.sort(per_window)[::-1][:max(1, n // 10)]
    near = _quarters(approach, per_window, first, "closest") if np.isfinite(approach).all() else []
    return {"horizon": horizon, "windows": n, "swarmnet": float(per_window.mean()),
            "at_step": {s: float(at_step[s - 1] / n) for s in (1, 2, 5, 10, 20, 40, horizon) if s <= horizon},
            "by_component": dict(zip(("x", "y", "vx", "vy"), (by_component / n).tolist())),
            "worst_tenth": float(worst.sum() / max(per_window.sum(), 1e-300)),
            "by_obstacle_approach": near, "by_turn": _quarters(np.concatenate(turn), per_window, first, "hardest_turn"),
            "by_speed": _speed_quarters(np.concatenate(agents)), "inside_obstacles": inside}


def _speed_quarters(agent_steps):
    """Agents' first predicted steps (K, 4: speed in the last input state, |dv| of the truth and of
    the prediction, error) in quarters by that speed: each quarter's range of it, its agent-steps,
    their mean |dv|s, their mean error and their share of the step's error. A model that does not
    know which way a slow agent turns predicts the mean of the turns, a smaller |dv| than the truth's."""
    speed, true_change, predicted_change, error = agent_steps.T
    total = max(error.sum(), 1e-300)
    return [{"speed": [float(speed[part].min()), float(speed[part].max())], "agent_steps": len(part),
             "true_change": float(true_change[part].mean()), "predicted_change": float(predicted_change[part].mean()),
             "at_step_1": float(error[part].mean()), "share": float(error[part].sum() / total)}
            for part in np.array_split(np.argsort(speed, kind="stable"), 4) if len(part)]


def _quarters(by, per_window, first, name):
    """The windows in quarters by `by` (K,): each quarter's range of it as `name`, its windows, their
    mean error, their mean error at step 1 (`first`, (K,)) and their share of the total error."""
    total = max(per_window.sum(), 1e-300)
    parts = [part for part in np.array_split(np.argsort(by, kind="stable"), 4) if len(part)]
    return [{name: [float(by[part].min()), float(by[part].max())], "windows": len(part),
             "swarmnet": float(per_window[part].mean()), "at_step_1": float(first[part].mean()),
             "share": float(per_window[part].sum() / total)}
            for part in parts]


def format_breakdown(breakdown):
    """error_breakdown() as text."""
    b = breakdown
    lines = [f"where the {b['horizon']}-step error ({b['swarmnet']:.4f} in our convention, {b['windows']} windows) "
             f"comes from:",
             "  at step       " + "".join(f"{s:>9}" for s in b["at_step"]),
             "                " + "".join(f"{v:9.3f}" for v in b["at_step"].values()),
             "  by component  " + "   ".join(f"{k} {v:.3f}" for k, v in b["by_component"].items()),
             f"  the worst tenth of the windows carries {100 * b['worst_tenth']:.1f}% of the error"]
    for q in b["by_obstacle_approach"]:
        lines.append(f"  closest approach to an obstacle's centre {q['closest'][0]:6.2f} to {q['closest'][1]:6.2f}: "
                     f"{q['windows']} windows, {q['swarmnet']:.4f}")
    for q in b["by_turn"]:
        lines.append(f"  the truth's hardest turn |dv|/dt {q['hardest_turn'][0]:7.2f} to {q['hardest_turn'][1]:7.2f}: "
                     f"{q['windows']} windows, {q['swarmnet']:.4f} ({100 * q['share']:.1f}% of the error; "
                     f"{q['at_step_1']:.4f} at step 1)")
    for q in b["by_speed"]:
        lines.append(f"  agents at speed {q['speed'][0]:6.2f} to {q['speed'][1]:6.2f}: {q['agent_steps']} agent-steps, "
                     f"{q['at_step_1']:.4f} at step 1 ({100 * q['share']:.1f}% of it); their |dv| predicted "
                     f"{q['predicted_change']:.3f}, true {q['true_change']:.3f}")
    if b["by_obstacle_approach"]:
        lines.append(f"  the windows' predicted agent-steps inside an obstacle: {b['inside_obstacles']['predicted']:,} "
                     f"(the truth's: {b['inside_obstacles']['truth']:,})")
    return "\n".join(lines)


def episodes_like_training(model, agents, episodes, seed):
    """Fresh episodes like the model's training data but with `agents` agents: the simulator,
    variant, parameters, obstacles, steps and dt its file's meta recorded (sims.py writes them)."""
    what = "--sizes: the meta of the model's training data"
    meta = model.info.get("data_meta") or {}
    simulator, variant, params, _ = sims.made_by(meta, what)
    missing = [key for key in ("obstacles", "steps", "dt") if key not in meta]
    if missing:
        raise ValueError(f"{what} has no '{missing[0]}'; expected how the data were made (files made by sims.py "
                         f"say it)")
    try:
        data = sims.simulate(simulator, episodes, agents=agents, obstacles=meta["obstacles"], steps=meta["steps"],
                             dt=meta["dt"], seed=seed, params=params, variant=variant)
        return ep.validate(sims.with_chase_graph(data) if meta.get("graph") == "chase" else data)
    except ValueError as err:
        raise ValueError(f"{what}: {err}") from None


HOW_DATA_ARE_MADE = ("simulator", "variant", "params", "obstacles", "steps", "dt")


def evaluate_sizes(models, sizes, horizons=(5, 40), episodes=100, seed=11, log=print):
    """evaluate() on fresh episodes of every swarm size in `sizes`, made once per size like the
    first model's training data and shared by all: [{agents: table}], one per model."""
    made = [{key: (model.info.get("data_meta") or {}).get(key) for key in HOW_DATA_ARE_MADE} for model in models]
    for i, how in enumerate(made[1:], 1):
        differs = [key for key in HOW_DATA_ARE_MADE if how[key] != made[0][key]]
        if differs:
            raise ValueError(f"--sizes: model {i + 1} was trained on data made otherwise than model 1's "
                             f"('{differs[0]}': {how[differs[0]]!r} against {made[0][differs[0]]!r}); "
                             f"expected models of one simulator and its settings")
    tables = [{} for _ in models]
    for agents in sizes:
        started = time.perf_counter()
        data = episodes_like_training(models[0], agents, episodes, seed)
        for table, model in zip(tables, models):
            table[agents] = evaluate(model, data, np.arange(episodes), horizons)
        log(f"  {agents:3d} agents: {episodes} fresh episodes (seed {seed}) evaluated in "
            f"{sn.clock(time.perf_counter() - started)}")
    return tables


def format_sizes(tables):
    """One model's evaluate_sizes() as text: a row per swarm size, SwarmNet and constant velocity,
    both conventions."""
    horizons = list(next(iter(tables.values()))["horizons"])
    columns = [(c, h) for c in ("ours", "authors") for h in horizons]
    lines = ["normalised MSE against swarm size: SwarmNet / constant velocity",
             f"{'agents':>6}" + "".join(f"{SHORT_NAMES[c] + ', ' + str(h) + ' steps':>24}" for c, h in columns)]
    for agents, table in tables.items():
        cells = [table["horizons"][h][c] for c, h in columns]
        lines.append(f"{agents:6d}" + "".join(f"{r['swarmnet']:12.4g} /{r['constant_velocity']:10.4g}" for r in cells))
    return "\n".join(lines)


SHORT_NAMES = {"ours": "ours", "authors": "authors'"}


def predict_episode(model, data, episode):
    """Roll the model out from an episode's first W states to its end: (T - W, A, 4)."""
    predictions, _ = predict_episodes(model, data, [episode])
    return predictions[0], next(g for g, members in sn.graph_groups(data) if episode in members)


def predict_episodes(model, data, episodes, history=None, batch=256):
    """Roll the model out from the first `history` states of each of `episodes` (default its window
    W; it reads the last W of them) to their end, all as one batch of a swarm shape: (predictions
    (len(episodes), T - history, A, 4) in the order of `episodes`, a Graph of that shape)."""
    states = np.asarray(data["states"], dtype=np.float32)
    W = model.config.window
    H, T = W if history is None else history, states.shape[1]
    if T < H + 1 or H < W:
        raise ValueError(f"episodes of {T} steps: a rollout needs at least {H + 1} (the model's window of {W}"
                         f"{f' within {H} given states' if H > W else ''} and one step to predict)")
    shapes = [s for s in sn.shape_groups(data) if np.isin(episodes, s.members).any()]
    if len(shapes) != 1:
        raise ValueError(f"episodes {list(episodes)}: expected episodes of one swarm shape, not {len(shapes)}")
    index = np.stack([np.asarray(episodes), np.zeros(len(episodes), dtype=np.int64)], axis=1)   # (B, 2)
    parts = []
    for graph, rows in sn.shape_batches(shapes, index, batch):
        window, future = sn.gather(states, rows, H, T - H)
        predictions, _ = sn.rollout_forward(window[:, H - W:], model.params, model.config, graph, model.scales,
                                            T - H, future[:, :, graph.context], keep=False)
        parts.append(predictions)
    return np.concatenate(parts), shapes[0].graphs[0]


def obstacle_in_the_way(data, episode, step):
    """Whether an obstacle of `episode` stands between the flock and the goal at `step`: the
    segment from the agents' centre to the goal passes through it, so a prediction from there
    must go round it."""
    kind, now = sn.node_kinds(data)[episode], data["states"][episode, step, :, :2].astype(np.float64)   # (N,), (N, 2)
    if not (kind == ep.GOAL).any():
        return False
    radius = ep.meta_param(data["meta"], "obstacle_radius", 1.0)
    start, goal = now[kind == ep.AGENT].mean(axis=0), now[kind == ep.GOAL][0]
    for centre in now[kind == ep.OBSTACLE]:
        along = np.clip(np.dot(centre - start, goal - start) / max(np.dot(goal - start, goal - start), 1e-12), 0, 1)
        if np.linalg.norm(start + along * (goal - start) - centre) < radius:   # the segment's nearest point
            return True
    return False


def route(data, episode, agents, predicted):
    """How a rollout's agents end and pass the obstacles, each beside the truth's as (predicted,
    true): "goal", the mean distance to the goal at the last step; "clearance", the closest
    approach to an obstacle's surface (negative: inside); "inside", the share of agent-steps
    inside an obstacle. predicted (P, A, 4), the episode's last P steps."""
    states, kind = data["states"][episode].astype(np.float64), sn.node_kinds(data)[episode]   # (T, N, 4), (N,)
    radius = ep.meta_param(data["meta"], "obstacle_radius", 1.0)
    truth, predicted = states[-len(predicted):, agents, :2], np.asarray(predicted, dtype=np.float64)[..., :2]
    goal, obstacles = states[0, kind == ep.GOAL, :2], states[0, kind == ep.OBSTACLE, :2]
    gaps = [obstacle_gaps(paths, obstacles, radius) for paths in (predicted, truth)]   # (P, A) each
    ends = [np.linalg.norm(paths[-1] - goal[0], axis=-1).mean() if len(goal) else np.nan for paths in (predicted, truth)]
    return {"goal": tuple(map(float, ends)), "clearance": tuple(float(g.min()) for g in gaps),
            "inside": tuple(float((g < 0).mean()) for g in gaps)}


def obstacle_gaps(paths, obstacles, radius):
    """The distance of every position of `paths` (..., A, 2) to the nearest obstacle's surface
    (negative: inside it), obstacles (..., K, 2) with the leading axes of `paths` but A (or ones
    that broadcast to them) -> (..., A); inf without an obstacle."""
    centres = np.asarray(obstacles, dtype=np.float64)[..., None, :, :]                  # (..., 1, K, 2)
    away = np.linalg.norm(np.asarray(paths, dtype=np.float64)[..., None, :] - centres, axis=-1)   # (..., A, K)
    return away.min(axis=-1, initial=np.inf) - radius


def obstacle_crossings(paths, obstacles, radius):
    """How often agents of `paths` (E, P, A, 2) are inside an obstacle (closer to its centre than
    `radius`) of `obstacles` (E, P, K, 2): {"agent_steps": how many of the E*P*A, "episodes": in
    how many of the E any agent is, "of_agent_steps": E*P*A, "of_episodes": E}."""
    inside = obstacle_gaps(paths, obstacles, radius) < 0                                # (E, P, A)
    return {"agent_steps": int(inside.sum()), "episodes": int(inside.any(axis=(1, 2)).sum()),
            "of_agent_steps": int(inside.size), "of_episodes": len(inside)}


def obstacle_passes(model, data, episodes):
    """obstacle_crossings of the model's rollouts from the first window of each of `episodes` to
    their end, and of the truth over the same steps, the control: ({"predicted", "truth"},
    predictions (E, T - W, A, 4), graph)."""
    predictions, graph = predict_episodes(model, data, episodes)
    future = np.asarray(data["states"])[np.asarray(episodes), model.config.window:].astype(np.float64)   # (E, P, N, 4)
    obstacles, radius = future[:, :, graph.obstacles, :2], ep.meta_param(data["meta"], "obstacle_radius", 1.0)
    counts = {"predicted": obstacle_crossings(predictions[..., :2], obstacles, radius),
              "truth": obstacle_crossings(future[:, :, graph.agents, :2], obstacles, radius)}
    return counts, predictions, graph


def moved_obstacle(data, episode, shifts, window):
    """Episode `episode` once for each of `shifts` (S, 2), as a file of S episodes: its first
    `window` recorded states with every obstacle moved by the shift (the agents as recorded), then
    the file's own simulator (sims.continuations) from the last of them, the obstacles where they
    were moved to: the truth a prediction from that window is measured against."""
    states = np.asarray(data["states"], dtype=np.float32)
    E, T, N, _ = states.shape
    kinds = sn.node_kinds(data)[episode]
    if not (kinds == ep.OBSTACLE).any() or not 1 <= window < T:
        raise ValueError(f"episode {episode}: expected an obstacle to move and a window of 1 to {T - 1} "
                         f"states (found {int((kinds == ep.OBSTACLE).sum())} obstacles, window {window})")
    shifts = np.asarray(shifts, dtype=np.float32)
    moved = np.repeat(states[episode][None], len(shifts), axis=0)                       # (S, T, N, 4)
    moved[:, :, kinds == ep.OBSTACLE, :2] += shifts[:, None, None]
    one = {**data, "states": moved, "node_kind": kinds,
           "edge_type": np.broadcast_to(data["edge_type"], (E, N, N))[episode]}
    for s in range(len(shifts)):                                   # the simulator continues one state at a time
        moved[s, window:] = sims.continuations(one, s, window - 1, T - window, 1)[0]
    return one


def held_out_episodes(model, data, log, split="test"):
    """The test split (or the validation split, to choose settings on) when `data` is a file the
    model was trained on, else every episode."""
    which = sn.trained_on(model, data)
    if which is not None:
        chosen = sn.training_files(model.info)[which]["split"][split]
        name = "test" if split == "test" else "validation"
        log(f"this is the model's training file: evaluating its {len(chosen)} held-out {name} episodes")
        return np.array(chosen)
    return np.arange(len(data["states"]))
