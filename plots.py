"""plots.py: a trained model's pictures: a rollout over the truth (one, or panels of several side
by side), a learning curve, error against swarm size, and SwarmNet+'s sampled futures. matplotlib
is imported only when a picture is drawn.
"""
import dataclasses

import numpy as np

import episodes as ep
import sims


CONVENTION_NAMES = {"ours": "our convention", "authors": "the authors' convention"}


def pyplot():
    """matplotlib.pyplot, drawing into files only: imported when the first picture is drawn."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, out, tight=True):
    """Write the figure at 110 dpi, cropped to what is drawn if `tight`, and free it."""
    fig.savefig(out, dpi=110, bbox_inches="tight" if tight else None)
    pyplot().close(fig)


def plot_sizes(tables, labels, out, title=""):
    """Error against swarm size, log scales: a panel per convention (rows) and horizon (columns),
    a line per model (tables[i] is labels[i]'s {agents: table}, over any of the sizes; e.g. a
    model fine-tuned on each larger size) and the first model's constant velocity, dashed."""
    plt = pyplot()
    sizes = sorted({n for table in tables for n in table})
    horizons = list(next(iter(tables[0].values()))["horizons"])
    fig, axes = plt.subplots(2, len(horizons), figsize=(5 * len(horizons), 7), sharex=True, squeeze=False,
                             layout="constrained")
    for row, convention in enumerate(("ours", "authors")):
        for ax, horizon in zip(axes[row], horizons):
            line = lambda table, name: ([n for n in sizes if n in table],
                                        [table[n]["horizons"][horizon][convention][name] for n in sizes if n in table])
            for i, (table, label) in enumerate(zip(tables, labels)):
                ax.loglog(*line(table, "swarmnet"), "o-", color=f"C{i}", label=label)
            ax.loglog(*line(tables[0], "constant_velocity"), "s--", color="0.4", label="constant velocity")
            ax.set_title(f"{horizon} steps, {CONVENTION_NAMES[convention]}", fontsize=9)
            ax.set(xlabel="agents", ylabel="normalised MSE")
            ax.xaxis.set_minor_locator(plt.NullLocator())   # only the sizes measured
            ax.set_xticks(sizes, [str(n) for n in sizes])
            ax.legend(fontsize=7)
    fig.suptitle(title or "error against swarm size")
    save(fig, out)



EDGE_STYLE = {ep.GOAL_EDGE: ("C2", "goal -> agent"), ep.OBSTACLE_EDGE: ("C3", "obstacle -> agent"),
              ep.AGENT_EDGE: ("0.65", "agent -> agent")}


def plot_graph(data, episode, step, out):
    """One episode's graph at one step: every node where it is, numbered by its index, and an arrow
    from source to destination along every edge, coloured by the edge's type."""
    plt = pyplot()
    kinds = ep.episode_kinds(data, episode)
    edge_type = np.asarray(data["edge_type"])
    edge_type = edge_type if edge_type.ndim == 2 else edge_type[episode]           # (N, N)
    xy = np.asarray(data["states"][episode, step, :, :2], dtype=np.float64)          # (N, 2)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    sims.draw_context(ax, data, episode, step)
    for t, (colour, label) in EDGE_STYLE.items():
        src, dst = np.nonzero(edge_type == t)
        ax.quiver(xy[src, 0], xy[src, 1], *(xy[dst] - xy[src]).T, color=colour, angles="xy", scale_units="xy",
                  scale=1, width=0.004, alpha=0.8, label=f"{label}: {len(src)} edges")
    agents = np.flatnonzero(kinds == ep.AGENT)
    ax.scatter(*xy[agents].T, c=plt.get_cmap("tab10")(np.arange(len(agents)) % 10), s=70, zorder=3, ec="k")
    for node, (x, y) in enumerate(xy):
        ax.annotate(str(node), (x, y), xytext=(6, 6), textcoords="offset points", fontsize=9)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"episode {episode}, step {step}: {len(kinds)} nodes, numbered by index", fontsize=9)
    save(fig, out)


def architecture_boxes(config, agents, context):
    """SwarmNet's step as (name, the tensor it makes) boxes, with the shapes of this configuration
    for B windows of `agents` agents and `context` goal and obstacle nodes."""
    N, W, C, H = agents + context, config.window, config.conv[-1] if config.conv else 4, config.edge[-1]
    steps = " -> ".join(str(W - 2 * i) for i in range(len(config.conv) + 1))
    edges = agents * (agents - 1)
    return [("window of states", f"(B, {W}, {N}, 4)"),
            (f"Conv1D over time x {len(config.conv)} (steps {steps})", f"node encodings h  (B, {N}, {C})"),
            (f"Eq. (1): edge MLPs, one per edge type, on [h_src, h_dst] ({2 * C})",
             f"messages  (B, E_t, {H}), E_t = {edges} agent -> agent"),
            (f"Eq. (2): the {config.aggregation} of each agent's incoming messages, summed over types", f"gathered  (B, {agents}, {H})"),
            (f"Eq. (3): node MLP on [last state, gathered] ({4 + H})", f"(B, {agents}, {config.node[-1]})"),
            ("dense read-out, in units of each component's typical step", f"change  (B, {agents}, 4)"),
            ("last state + change" + (", the position then moved by dt x the new velocity"
                                      if config.readout == "kinematic" else ""), f"next agent states  (B, {agents}, 4)")]


def plot_architecture(config, agents, context, out):
    """SwarmNet's step drawn top to bottom, each box the operation and the shape of what it makes."""
    plt = pyplot()
    boxes = architecture_boxes(config, agents, context)
    fig, ax = plt.subplots(figsize=(7.5, 1.0 * len(boxes)))
    for i, (operation, tensor) in enumerate(boxes):
        y = len(boxes) - 1 - i
        ax.text(0.5, y, f"{operation}\n{tensor}", ha="center", va="center", fontsize=9,
                bbox=dict(boxstyle="round,pad=0.4", fc="C0" if i else "0.85", alpha=0.25 if i else 1))
        if i:
            ax.annotate("", (0.5, y + 0.32), (0.5, y + 0.68), arrowprops=dict(arrowstyle="->", color="0.3"))
    ax.set(xlim=(0, 1), ylim=(-0.6, len(boxes) - 0.4))
    ax.axis("off")
    ax.set_title(f"one step of SwarmNet: {agents} agents and {context} context nodes, B windows", fontsize=10)
    save(fig, out)


@dataclasses.dataclass(frozen=True)
class Panel:
    """One rollout to draw: episode `episode` of `data` (its true paths, goal and obstacles), its
    first `history` states given, and the model's predicted states (P, A, 4) of the steps after."""
    data: dict
    episode: int
    predicted: np.ndarray
    history: int
    title: str = ""


def draw_rollout(ax, panel, agents=None):
    """A rollout on `ax` as in the paper: the true paths grey dashed, the given states black, each
    predicted step an arrow in its agent's colour; `agents` (places among the agents) draws only
    those, each in the colour it has among all."""
    plt = pyplot()
    nodes = np.flatnonzero(ep.episode_kinds(panel.data, panel.episode) == ep.AGENT)
    chosen = np.arange(len(nodes)) if agents is None else np.asarray(agents)
    truth = np.asarray(panel.data["states"][panel.episode])[:, nodes[chosen], :2]         # (T, a, 2)
    H = panel.history
    paths = np.concatenate([truth[H - 1:H], np.asarray(panel.predicted)[:, chosen, :2]])   # (1 + P, a, 2)
    sims.draw_context(ax, panel.data, panel.episode, H - 1)
    ax.plot(truth[..., 0], truth[..., 1], "--", color="0.55", lw=1.0)
    ax.plot(truth[:H, :, 0], truth[:H, :, 1], "-", color="k", lw=2.0)
    start, step = paths[:-1].reshape(-1, 2), np.diff(paths, axis=0).reshape(-1, 2)     # (P * a, 2), step-major
    colours = np.tile(plt.get_cmap("tab10")(chosen % 10), (len(paths) - 1, 1))         # agent a's colour at a
    ax.quiver(start[:, 0], start[:, 1], step[:, 0], step[:, 1], color=colours, angles="xy", scale_units="xy",
              scale=1, width=0.005, headwidth=4, headlength=4, headaxislength=3.5)
    ax.update_datalim(paths.reshape(-1, 2))                        # quiver does not widen the view to its tips
    ax.autoscale_view()
    ax.set_title(panel.title, fontsize=9)


def rollout_legend(ax, history, label="SwarmNet rollout"):
    """The legend of draw_rollout's lines."""
    ax.plot([], [], "--", color="0.55", label="truth")
    ax.plot([], [], "-", color="k", lw=2.0, label=f"given ({history} steps)")
    ax.plot([], [], "-", color=pyplot().get_cmap("tab10")(0), label=label)
    ax.legend(loc="best", fontsize=7)


def plot_prediction(data, episode, predictions, window, out, title=""):
    """Predicted trajectories (coloured arrows) over the true ones (grey dashed), as in the paper."""
    fig, ax = pyplot().subplots(figsize=(6.5, 6.5))
    draw_rollout(ax, Panel(data, episode, predictions, window,
                           title or f"episode {episode}: {len(predictions)}-step rollout"))
    rollout_legend(ax, window)
    save(fig, out)


def plot_rollouts(panels, out, rows=(None,), title="", share=False, label="prediction"):
    """The panels side by side, a row for each of `rows` (None: every agent, or the places of the
    agents to draw alone, for visibility), `share` one view for all (to see what moved)."""
    plt = pyplot()
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(3.6 * len(panels), 3.8 * len(rows)), squeeze=False,
                             sharex=share, sharey=share, layout="constrained")
    for row, agents in zip(axes, rows):
        for ax, panel in zip(row, panels):
            shown = panel if agents is None else dataclasses.replace(
                panel, title=f"{panel.title}: agents {', '.join(map(str, agents))}")
            draw_rollout(ax, shown, agents)
    rollout_legend(axes[0, 0], panels[0].history, label)
    fig.suptitle(title, fontsize=10)
    save(fig, out)


def plot_history(history, out):
    """Training loss and validation score per epoch, log scale, one shade per curriculum stage."""
    plt = pyplot()
    epochs = np.arange(1, len(history) + 1)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(epochs, [r["train"] for r in history], "o-", label="training loss (at the stage's horizon)")
    ax.semilogy(epochs, [r["val"] for r in history], "s-", label="validation score (rollouts at the last horizon)")
    for stage in sorted({r["stage"] for r in history}):
        in_stage = [i + 1 for i, r in enumerate(history) if r["stage"] == stage]
        ax.axvspan(in_stage[0] - 0.5, in_stage[-1] + 0.5, color=f"C{stage % 10}", alpha=0.08)
        ax.text(np.mean(in_stage), ax.get_ylim()[1], f"P={history[in_stage[0] - 1]['horizon']}",
                ha="center", va="top", fontsize=8)
    ax.set(xlabel="epoch", ylabel="normalised MSE")
    ax.legend(fontsize=8)
    save(fig, out)


def plot_samples(data, episode, start, window, futures, truth, graph, out, highlight=(0, 1), at=30, title="",
                 reference=None):
    """The paper's SwarmNet+ figure: every agent's sampled futures (thin lines: their envelope),
    two agents highlighted, the truth dashed, and the distributions of x and y `at` steps ahead
    for the highlighted agents. `reference` (M, P, A, 4), e.g. the simulator's own continuations
    of the same state, is drawn as an outline over those distributions, to compare with."""
    plt = pyplot()
    S, P = futures.shape[:2]
    at = min(at, P)
    given = np.asarray(data["states"][episode])[start:start + window, graph.agents, :2]    # (W, A, 2)
    fig = plt.figure(figsize=(12, 6.5), layout="constrained")
    grid = fig.add_gridspec(2, 3, width_ratios=[2, 1, 1])
    ax = fig.add_subplot(grid[:, 0])
    sims.draw_context(ax, data, episode, start + window - 1)
    colours = plt.get_cmap("tab10")
    lines = max(0.02, min(0.3, 8.0 / S))
    paths = np.concatenate([np.repeat(given[None, -1:], S, axis=0), futures[..., :2]], axis=1)   # (S, 1 + P, A, 2)
    for a in range(given.shape[1]):
        colour, alpha = (colours(highlight.index(a)), lines) if a in highlight else ("0.6", lines / 2)
        ax.plot(paths[:, :, a, 0].T, paths[:, :, a, 1].T, "-", color=colour, lw=0.7, alpha=alpha)
    future = np.concatenate([given[-1:], truth[..., :2]])                   # (1 + P, A, 2)
    ax.plot(future[..., 0], future[..., 1], "--", color="k", lw=1.2)
    ax.plot(given[..., 0], given[..., 1], "-", color="k", lw=2.5)
    ahead = truth[at - 1, list(highlight)]
    ax.plot(ahead[:, 0], ahead[:, 1], "x", color="k", ms=9)
    ax.plot([], [], "--", color="k", label="truth")
    ax.plot([], [], "-", color=colours(0), label=f"{S} sampled futures")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"episode {episode}: {S} futures of {P} steps")
    for row, a in enumerate(highlight[:2]):
        for k, name in enumerate("xy"):
            hist = fig.add_subplot(grid[row, 1 + k])
            values = futures[:, at - 1, a, k]
            bins = 30
            if reference is not None:
                # Shared bins, both normalised: the samples and the simulator are read as densities.
                bins = np.histogram_bin_edges(np.concatenate([values, reference[:, at - 1, a, k]]), bins=30)
                hist.hist(reference[:, at - 1, a, k], bins=bins, density=True, histtype="step", color="k",
                          lw=1.5, label="simulator")
            hist.hist(values, bins=bins, density=reference is not None, color=colours(row), alpha=0.8,
                      label="SwarmNet+")
            hist.axvline(truth[at - 1, a, k], color="k", ls="--", label="truth")
            hist.set_title(f"agent {a}: {name} at step {at}", fontsize=9)
            hist.legend(fontsize=7)
    save(fig, out, tight=False)
