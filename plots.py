"""plots.py: a trained model's pictures: a rollout over the truth, a learning curve, error against
swarm size, and SwarmNet+'s sampled futures. matplotlib is imported only when a picture is drawn.
"""
import numpy as np

import sims


CONVENTION_NAMES = {"ours": "our convention", "authors": "the authors' convention"}


def plot_sizes(tables, labels, out, title=""):
    """Error against swarm size, log scales: a panel per convention (rows) and horizon (columns),
    a line per model (tables[i] is labels[i]'s {agents: table}, over any of the sizes; e.g. a
    model fine-tuned on each larger size) and the first model's constant velocity, dashed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sizes = sorted({n for table in tables for n in table})
    first = next(iter(tables[0].values()))
    horizons = list(first["horizons"])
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
            ax.set_xlabel("agents")
            ax.set_ylabel("normalised MSE")
            ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())   # only the sizes measured
            ax.set_xticks(sizes, [str(n) for n in sizes])
            ax.legend(fontsize=7)
    fig.suptitle(title or "error against swarm size")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_prediction(data, episode, predictions, graph, window, out, title=""):
    """Predicted trajectories (coloured, arrows) over the true ones (grey dashed), as in the paper."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    states = data["states"][episode]                               # (T, N, 4)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    sims.draw_context(ax, data, episode)
    colours = plt.get_cmap("tab10")
    for a, node in enumerate(graph.agents):
        truth = states[:, node, :2]
        ax.plot(truth[:, 0], truth[:, 1], "--", color="0.55", lw=1.2)
        path = np.concatenate([truth[window - 1:window], predictions[:, a, :2]])
        ax.plot(path[:, 0], path[:, 1], "-", color=colours(a % 10), lw=1.8)
        ax.plot(truth[:window, 0], truth[:window, 1], "-", color="k", lw=2.5)
        ax.annotate("", path[-1], path[-2], arrowprops=dict(arrowstyle="->", color=colours(a % 10), lw=1.8))
    ax.plot([], [], "--", color="0.55", label="truth")
    ax.plot([], [], "-", color="k", lw=2.5, label=f"given ({window} steps)")
    ax.plot([], [], "-", color=colours(0), label="SwarmNet rollout")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"episode {episode}: {len(predictions)}-step rollout")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_history(history, out):
    """Training loss and validation score per epoch, log scale, one shade per curriculum stage."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    epochs = np.arange(1, len(history) + 1)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(epochs, [r["train"] for r in history], "o-", label="training loss (at the stage's horizon)")
    ax.semilogy(epochs, [r["val"] for r in history], "s-", label="validation score (rollouts at the last horizon)")
    for stage in sorted({r["stage"] for r in history}):
        in_stage = [i + 1 for i, r in enumerate(history) if r["stage"] == stage]
        ax.axvspan(in_stage[0] - 0.5, in_stage[-1] + 0.5, color=f"C{stage % 10}", alpha=0.08)
        ax.text(np.mean(in_stage), ax.get_ylim()[1], f"P={history[in_stage[0] - 1]['horizon']}",
                ha="center", va="top", fontsize=8)
    ax.set_xlabel("epoch")
    ax.set_ylabel("normalised MSE")
    ax.legend(fontsize=8)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_samples(data, episode, start, window, futures, truth, graph, out, highlight=(0, 1), at=30, title="",
                 reference=None):
    """The paper's SwarmNet+ figure: every agent's sampled futures (thin lines: their envelope),
    two agents highlighted, the truth dashed, and the distributions of x and y `at` steps ahead
    for the highlighted agents. `reference` (M, P, A, 4), e.g. the simulator's own continuations
    of the same state, is drawn as an outline over those distributions, to compare with."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    S, P, A, _ = futures.shape
    at = min(at, P)
    states = np.asarray(data["states"][episode])                   # (T, N, 4)
    fig = plt.figure(figsize=(12, 6.5), layout="constrained")
    grid = fig.add_gridspec(2, 3, width_ratios=[2, 1, 1])
    ax = fig.add_subplot(grid[:, 0])
    sims.draw_context(ax, data, episode, start + window - 1)
    colours = plt.get_cmap("tab10")
    lines = max(0.02, min(0.3, 8.0 / S))
    for a, node in enumerate(graph.agents):
        chosen = a in highlight
        colour = colours(highlight.index(a)) if chosen else "0.6"
        given = states[start:start + window, node, :2]
        for sample in futures[:, :, a, :2]:
            path = np.concatenate([given[-1:], sample])
            ax.plot(path[:, 0], path[:, 1], "-", color=colour, lw=0.7, alpha=lines if chosen else lines / 2)
        path = np.concatenate([given[-1:], truth[:, a, :2]])
        ax.plot(path[:, 0], path[:, 1], "--", color="k", lw=1.2)
        ax.plot(given[:, 0], given[:, 1], "-", color="k", lw=2.5)
        if chosen:
            ax.plot(*truth[at - 1, a, :2], "x", color="k", ms=9)
    ax.plot([], [], "--", color="k", label="truth")
    ax.plot([], [], "-", color=colours(0), label=f"{S} sampled futures")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"episode {episode}: {S} futures of {P} steps")
    for row, a in enumerate(highlight[:2]):
        for col, (k, name) in enumerate(((0, "x"), (1, "y"))):
            hist = fig.add_subplot(grid[row, 1 + col])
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
    fig.savefig(out, dpi=110)
    plt.close(fig)
