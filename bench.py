"""bench.py: how fast training runs, against this machine's own matrix multiply."""
import ctypes
import dataclasses
import time

import numpy as np
from threadpoolctl import threadpool_limits

import episodes as ep
import swarmnet as sn


def step_products(config, graph, batch):
    """The matrix products of one training step at a 1-step horizon, as (rows, inner, columns):
    every dense layer's forward x @ W, and then its backward's dout @ W.T and x.T @ dout. The
    one-hot sums along edges are bookkeeping, not model work, and are not listed."""
    N, A = len(graph.agents) + len(graph.context), len(graph.agents)
    forward, steps, channels = [], config.window, 4
    for filters in config.conv:
        steps -= config.kernel - 1
        forward.append((batch * N * steps, config.kernel * channels, filters))   # im2col
        channels = filters
    for t in sn.edge_types(config):
        edges = len(graph.src[t])
        if edges:                                                  # the first layer acts on the nodes
            forward += [(batch * N, channels, config.edge[0]), (batch * A, channels, config.edge[0])]
            forward += [(batch * edges, sn.GEOMETRY, config.edge[0])] * config.geometry   # the edges' products
            forward += [(batch * edges, a, b) for a, b in zip(config.edge, config.edge[1:])]
    width = 4 + config.edge[-1]
    for hidden in config.node + (4,):
        forward.append((batch * A, width, hidden))
        width = hidden
    return forward, [shape for m, k, n in forward for shape in ((m, n, k), (k, m, n))]


def forward_flops(config, graph):
    """Multiply-add FLOPs of one step's forward pass for one window (its matrix products)."""
    return sum(2 * m * k * n for m, k, n in step_products(config, graph, 1)[0])


def product_seconds(shapes, repeats=7, seed=0):
    """This machine's own time for each float32 product (m, k) @ (k, n): {shape: seconds}, the
    median of `repeats` timings, each of enough calls to last a millisecond."""
    rng, seconds = np.random.default_rng(seed), {}
    for m, k, n in sorted(set(shapes)):
        a = rng.standard_normal((m, k), dtype=np.float32)
        b = rng.standard_normal((k, n), dtype=np.float32)
        calls = max(1, int(1e-3 * _rate(lambda: a @ b, 0.0)))
        timings = []
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(calls):
                a @ b
            timings.append((time.perf_counter() - start) / calls)
        seconds[(m, k, n)] = float(np.median(timings))
    return seconds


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


def bench(batch=256, seconds=2.0, threads=None, log=print):
    """Training speed of the default and paper configurations and the default with --geometry with 5
    agents at `batch`, and of the default with 20 agents at batch 64, each against this machine's own
    float32 products of the step's shapes, timed in the same run: the ratio is the time those products
    alone take over the step's time. `threads` limits BLAS's threads (default: all)."""
    default, geometry = sn.CONFIGS["default"], dataclasses.replace(sn.CONFIGS["default"], geometry=True)
    cases = (("default", default, 5, batch), ("paper", sn.CONFIGS["paper"], 5, batch),
             ("geometry", geometry, 5, batch), ("default", default, 20, 64))   # (name, config, agents, batch)
    with threadpool_limits(threads, user_api="blas"):
        log(f"training step, 1-step horizon, goal + obstacle; BLAS threads: {threads or 'all'}; products: "
            f"the step's own matrix products, each timed alone (median of 7)")
        log(f"{'config':8} {'agents':>6} {'batch':>5} {'weights':>8} {'windows/s':>10} {'step ms':>8} "
            f"{'products ms':>11} {'GFLOP/s':>8} {'ratio':>6}")
        for name, config, agents, batch in cases:
            rate, graph = training_step_rate(config, agents=agents, batch=batch, seconds=seconds)
            forward, backward = step_products(config, graph, batch)
            alone = product_seconds(forward + backward)
            products = sum(alone[shape] for shape in forward + backward)
            flops = sum(2 * m * k * n for m, k, n in forward + backward)
            weights = sum(np.prod(shape) for shape, _ in config.layout().values())
            log(f"{name:8} {agents:6d} {batch:5d} {weights:8,} {rate:10,.0f} {1e3 * batch / rate:8.2f} "
                f"{1e3 * products:11.2f} {flops * rate / batch / 1e9:8.1f} {100 * products * rate / batch:5.0f}%")


def faults_of_temporaries(repeats=10):
    """The page faults per repeat of eight 3 MiB temporaries alive at once, like a training step's:
    about 6,000 with glibc's defaults, about none once reuse_freed_memory() has run."""
    import resource                                                # POSIX only: imported where it is used

    def step():
        arrays = [np.ones((1024, 768), np.float32) for _ in range(8)]
        return sum(float(a[0, 0]) for a in arrays)
    step()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeats):
        step()
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / repeats


def reuse_freed_memory():
    """Ask glibc's malloc to keep freed memory for the next allocation instead of handing it back
    to the operating system; True if it could (Linux with glibc), False elsewhere (nothing changes).

    A training step allocates the same large temporaries every time (one edge layer's activations
    for 256 windows are 2.6 MB). By default glibc returns blocks that large to the OS when they are
    freed, so the next step faults its memory in again page by page, and those faults were about
    an eighth of a step here (docs/speed.md). Blocks above 32 MiB (the data set) still come from
    and go back to the OS. The setting is process-wide, so only the command lines and experiments' workers call it.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):                              # not glibc (macOS, Windows, musl)
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3                    # from glibc's <malloc.h>
    return bool(mallopt(M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(M_TRIM_THRESHOLD, 1 << 30))
