"""bench.py: how fast training runs, against this machine's own matrix multiply."""
import ctypes
import time

import numpy as np

import episodes as ep
import swarmnet as sn


def forward_flops(config, graph):
    """Multiply-add FLOPs of one step's forward pass for one window (matrix products only; the
    one-hot sums along edges are bookkeeping, not model work, and are not counted)."""
    N, A = len(graph.agents) + len(graph.context), len(graph.agents)
    flops, steps, channels = 0, config.window, 4
    for filters in config.conv:
        steps -= config.kernel - 1
        flops += 2 * N * steps * config.kernel * channels * filters
        channels = filters
    for t in sn.edge_types(config):
        edges = len(graph.src[t])
        if edges:
            flops += 2 * (N + A) * channels * config.edge[0]     # the first layer, on the nodes
            flops += sum(2 * edges * a * b for a, b in zip(config.edge, config.edge[1:]))
    width = 4 + config.edge[-1]
    for hidden in config.node + (4,):
        flops += 2 * A * width * hidden
        width = hidden
    return flops


def _boids_graph(agents, obstacles=1):
    kind = np.array([ep.GOAL] + [ep.OBSTACLE] * obstacles + [ep.AGENT] * agents)
    return sn.Graph.build(kind, ep.edge_types(kind)), len(kind)


def _rate(work, seconds):
    """Calls per second of work(), timed for about `seconds` after one warm-up call."""
    work()
    calls, start = 0, time.perf_counter()
    while calls < 3 or time.perf_counter() - start < seconds:
        work()
        calls += 1
    return calls / (time.perf_counter() - start)


def training_step_rate(config, agents=5, batch=256, seconds=2.0, seed=0):
    """Training windows per second, the whole step (gather, forward, backward, penalty, Adam) at a
    1-step horizon, on random data of `agents` agents with a goal and an obstacle."""
    rng = np.random.default_rng(seed)
    graph, N = _boids_graph(agents)
    states = rng.standard_normal((batch, config.window + 1, N, 4)).astype(np.float32)   # (E, T, N, 4)
    index = np.stack([np.arange(batch), np.zeros(batch, dtype=int)], axis=1)           # (B, 2)
    unit = np.ones(4, np.float32)
    model = sn.Model(sn.init_params(config, rng), config, sn.Scales(0 * unit, unit, unit, 1.0))
    adam = {}

    def step():
        _, grads = sn.batch_gradients(model, states, graph, index, 1, rng)   # rng: the input noise, if any
        _, penalty_grads = sn.l2_forward(model.params, config.weight_decay)
        for name, g in penalty_grads.items():
            grads[name] += g
        sn.adam_update(model.params, grads, adam, 1e-6)

    return batch * _rate(step, seconds), graph


def bench(batch=256, seconds=2.0, log=print):
    """Training speed of both configurations against this machine's own float32 matmul."""
    log(f"training step, 1-step horizon, batch {batch}, 5 agents + goal + obstacle "
        f"(GFLOP/s counts 3x the forward matrix products: forward + backward)")
    log(f"{'config':8} {'weights':>8} {'windows/s':>10} {'GFLOP/s':>8} {'matmul GFLOP/s':>15} {'ratio':>6}")
    rng = np.random.default_rng(0)
    for name in ("default", "paper"):                              # "plus" is the default's speed
        config = sn.CONFIGS[name]
        rate, graph = training_step_rate(config, batch=batch, seconds=seconds)
        achieved = 3 * forward_flops(config, graph) * rate / 1e9
        # The reference: the model's main product, all edges of a batch through one edge layer.
        rows, width = batch * sum(len(s) for s in graph.src.values()), config.edge[0]
        a = rng.standard_normal((rows, width)).astype(np.float32)
        b = rng.standard_normal((width, config.edge[1])).astype(np.float32)
        matmul = 2 * rows * width * config.edge[1] * _rate(lambda: a @ b, seconds) / 1e9
        weights = sum(p.size for p in sn.init_params(config, rng).values())
        log(f"{name:8} {weights:8,} {rate:10,.0f} {achieved:8.1f} {matmul:15.1f} {100 * achieved / matmul:5.0f}%")
    log("time per training window as the swarm grows (default config, batch 64):")
    log(f"{'agents':>6} {'edges':>6} {'ms/window':>10}")
    for agents in (5, 10, 20, 40):
        rate, graph = training_step_rate(sn.CONFIGS["default"], agents=agents, batch=64, seconds=seconds / 2)
        log(f"{agents:6d} {sum(len(s) for s in graph.src.values()):6d} {1e3 / rate:10.3f}")


def reuse_freed_memory():
    """Ask glibc's malloc to keep freed memory for the next allocation instead of handing it back
    to the operating system; True if it could (Linux with glibc), False elsewhere (nothing changes).

    A training step allocates the same large temporaries every time (one edge layer's activations
    for 256 windows are 2.6 MB). By default glibc returns blocks that large to the OS when they are
    freed, so the next step faults its memory in again page by page, and those faults were about
    an eighth of a step here (docs/speed.md). Blocks above 32 MiB (the data set) still come from
    and go back to the OS. The setting is process-wide, so only the command line calls it.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):                              # not glibc (macOS, Windows, musl)
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3                    # from glibc's <malloc.h>
    return bool(mallopt(M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(M_TRIM_THRESHOLD, 1 << 30))
