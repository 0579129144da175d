"""baselines.py: the rivals and ablations of the paper's Tables I and II, built from swarmnet.py.

    python baselines.py train --arch decoder --data boids.npz --out decoder.npz [swarmnet.py train's flags]
    python baselines.py eval --model decoder.npz --data boids.npz --steps 5 40     # as swarmnet.py eval
    python baselines.py archs                                                       # what each --arch is

The ladder of Table II, from Kipf et al.'s decoder to SwarmNet, is a set of configurations of
swarmnet.py's own model, not copies of it; each rung changes one of the paper's three ideas:

    decoder                Kipf's MLP decoder: the last state only (no Conv1D), agents only (no
                           context), trained as NRI trains it (below)
    decoder-context        + the goal and the obstacles as context nodes
    decoder-conv           + the Conv1D encoder over a window of 7 states, without context
    decoder-conv-context   + both
    swarmnet               + the curriculum: SwarmNet (Context), the default configuration
    swarmnet-no-context    SwarmNet without the goal and obstacles (Table I's "SwarmNet")

"Trained as NRI trains it": NRI's decoder predicts 10 steps from the truth, then is given the
truth again ("teacher forcing every 10 steps"), with Adam at 5e-4 and no curriculum. A 10-step
window started at every step of an episode is exactly such a segment, so that is one curriculum
stage at horizon 10. It gets the training work (windows x steps predicted) of the curriculum it
replaces, so that each rung of the ladder trains as long: 7 epochs for the default's 10, 5, 3, 3
epochs at horizons 1, 3, 5, 10. Everything else (widths, gathering, read-out, input noise) is the
base configuration's (`--config`, and every flag of `swarmnet.py train` still applies and wins),
so the rungs differ only in what their names say; `--config paper` gives the paper's sum and
read-out.

Not built yet (issue 12 goes on): the LSTM over the whole swarm and Kipf's full NRI (the encoder
that infers the edges). swarmnet.py never imports this file.
"""
import argparse
import dataclasses
import sys
import typing

import numpy as np

import sims
import swarmnet as sn

# Shape legend as in swarmnet.py: B batch, T time steps, C input channels, H hidden units.

# ---- 1. The LSTM layer: forward beside backward ------------------------------------------------
#
# One layer over a sequence. Each step's four gates come from one product of [x_t, h_{t-1}] with
# the stacked weights (input, forget, output gates and the candidate, H columns each):
#     i, f, o = sigmoid(.), g = tanh(.),  c_t = f * c_{t-1} + i * g,  h_t = o * tanh(c_t).
# Backward runs the steps in reverse; two gradients flow from step t back to step t-1: through
# h_{t-1} (it fed the gates) and along the cell, d c_{t-1} = f_t * d c_t, the path that lets the
# gradient cross many steps without passing through a squashing function.

def sigmoid(x):
    """1 / (1 + e^-x) without overflow for large negative x (tanh form)."""
    return 0.5 * (np.tanh(0.5 * x) + 1)


def lstm_forward(x, Wx, Wh, b):
    """x (B, T, C), Wx (C, 4H), Wh (H, 4H), b (4H,) -> every step's hidden state (B, T, H), cache.

    The state starts at zero. The input part of the gates, x @ Wx, is one product for all steps;
    only h_{t-1} @ Wh has to wait for the step before.
    """
    B, T, _ = x.shape
    H = Wh.shape[0]
    from_inputs = sn.matmul_last(x, Wx) + b                        # (B, T, 4H)
    h, c = np.zeros((B, H), dtype=x.dtype), np.zeros((B, H), dtype=x.dtype)
    hs, steps = np.empty((B, T, H), dtype=x.dtype), []
    for t in range(T):
        gates = from_inputs[:, t] + h @ Wh                         # (B, 4H)
        i, f, o = sigmoid(gates[:, :H]), sigmoid(gates[:, H:2 * H]), sigmoid(gates[:, 2 * H:3 * H])
        g = np.tanh(gates[:, 3 * H:])
        c_previous, h_previous = c, h
        c = f * c_previous + i * g                                 # (B, H)
        tanh_c = np.tanh(c)
        h = o * tanh_c
        hs[:, t] = h
        steps.append((i, f, o, g, c_previous, h_previous, tanh_c))
    return hs, (x, Wx, Wh, steps)


def lstm_backward(d_hs, cache):
    """d_hs (B, T, H), the gradient on every step's hidden state -> dx (B, T, C), dWx, dWh, db."""
    x, Wx, Wh, steps = cache
    B, T, H = d_hs.shape
    d_gates = np.empty((B, T, 4 * H), dtype=d_hs.dtype)            # (B, T, 4H)
    dWh = np.zeros_like(Wh)
    dh_next, dc_next = np.zeros((B, H), dtype=d_hs.dtype), np.zeros((B, H), dtype=d_hs.dtype)
    for t in reversed(range(T)):
        i, f, o, g, c_previous, h_previous, tanh_c = steps[t]
        dh = d_hs[:, t] + dh_next                                  # from the output, and from step t+1
        dc = dc_next + dh * o * (1 - tanh_c ** 2)                  # along the cell, and through h = o tanh(c)
        d_gates[:, t, :H] = dc * g * i * (1 - i)                   # sigmoid' = s (1 - s)
        d_gates[:, t, H:2 * H] = dc * c_previous * f * (1 - f)
        d_gates[:, t, 2 * H:3 * H] = dh * tanh_c * o * (1 - o)
        d_gates[:, t, 3 * H:] = dc * i * (1 - g ** 2)              # tanh' = 1 - tanh^2
        dWh += h_previous.T @ d_gates[:, t]
        dh_next = d_gates[:, t] @ Wh.T                             # (B, H)
        dc_next = dc * f
    dx = sn.matmul_last(d_gates, Wx.T)                             # (B, T, C)
    dWx = x.reshape(-1, x.shape[-1]).T @ d_gates.reshape(-1, 4 * H)
    db = sn.column_sums(d_gates.reshape(-1, 4 * H))
    return dx, dWx, dWh, db


# ---- 2. Table I's LSTM: the whole swarm as one sequence ----------------------------------------

@dataclasses.dataclass(frozen=True)
class LSTMConfig(sn.Config):
    """The LSTM of Table I: each time step of the window is the whole swarm's state flattened into
    one vector (every node's x, y, vx, vy, goal and obstacles included), stacked LSTM layers read
    the W steps, and a linear read-out of the last hidden state gives every agent's change of
    state, added to its last state as in SwarmNet (the same read-out options). It sees no graph,
    so it is tied to the number and order of nodes it was trained on (`nodes`, set from the data).
    SwarmNet's other fields keep their meaning where they have one (training, scales, read-out);
    conv, edge, node and aggregation are unused. Its weights are not penalised by weight_decay,
    which covers the MLPs' hidden weights.
    """
    ARCH: typing.ClassVar[str] = "lstm"
    hidden: tuple = (256,)            # widths of the stacked LSTM layers (--lstm-hidden)
    steps: int = 7                    # the window it reads: SwarmNet's 7
    nodes: tuple = ()                 # node kinds (sims.AGENT, GOAL, OBSTACLE) of its swarm, in order

    @property
    def window(self):
        return self.steps

    def check(self):
        super().check()
        if not self.hidden or not all(isinstance(h, int) and h >= 1 for h in self.hidden):
            raise ValueError(f"hidden = {self.hidden!r}: expected one or more LSTM widths >= 1")
        if not (isinstance(self.steps, int) and self.steps >= 1):
            raise ValueError(f"steps = {self.steps!r}: expected a whole number of steps >= 1")
        return self

    @property
    def agents(self):
        return sum(kind == sims.AGENT for kind in self.nodes)

    def layout(self):
        if not self.nodes:
            raise ValueError("the LSTM's swarm is not set: it takes the number and kinds of nodes from "
                             "its training data (LSTMConfig.for_data)")
        layout, width = {}, 4 * len(self.nodes)                    # the swarm's state, flattened
        for i, hidden in enumerate(self.hidden):
            layout[f"lstm{i}.Wx"] = ((width, 4 * hidden), width)
            layout[f"lstm{i}.Wh"] = ((hidden, 4 * hidden), hidden)
            layout[f"lstm{i}.b"] = ((4 * hidden,), hidden)
            width = hidden
        layout["out.W"], layout["out.b"] = ((width, 4 * self.agents), width), ((4 * self.agents,), width)
        return layout

    def for_data(self, files):
        layouts = {tuple(int(k) for k in kinds) for one in files
                   for kinds in np.asarray(one["node_kind"]).reshape(-1, one["states"].shape[2])}
        if len(layouts) > 1:
            counts = sorted({sum(k == sims.AGENT for k in kinds) for kinds in layouts})
            raise ValueError(f"the LSTM reads a fixed swarm, one vector of all its nodes' states; these episodes "
                             f"have {len(layouts)} node layouts ({', '.join(map(str, counts))} agents): "
                             f"expected one (SwarmNet takes any)")
        return dataclasses.replace(self, nodes=layouts.pop())

    def step_forward(self, window, params, graph, scales, rng=None, active=False):
        B, W, N, D = window.shape
        if N != len(self.nodes) or len(graph.agents) != self.agents:
            raise ValueError(f"the LSTM was trained on a swarm of {self.agents} agents and "
                             f"{len(self.nodes) - self.agents} goals and obstacles; these windows have "
                             f"{len(graph.agents)} agents and {N - len(graph.agents)} others: it reads a "
                             f"fixed number of nodes (SwarmNet reads any)")
        x = ((window - scales.mean) / scales.std).reshape(B, W, N * D)   # (B, W, N*4)
        caches = []
        for i in range(len(self.hidden)):
            x, c = lstm_forward(x, params[f"lstm{i}.Wx"], params[f"lstm{i}.Wh"], params[f"lstm{i}.b"])  # (B, W, H)
            caches.append(c)
        change, c_out = sn.dense_forward(x[:, -1], params["out.W"], params["out.b"])   # (B, A*4), units of delta
        prediction = sn.readout_forward(window[:, -1, graph.agents], change.reshape(B, -1, D), self, scales)
        return prediction, (window.shape, caches, c_out, self, graph, scales)

    @staticmethod
    def step_backward(d_prediction, cache):
        (B, W, N, D), caches, c_out, config, graph, scales = cache
        grads = {}
        d_last, d_change = sn.readout_backward(d_prediction, config, scales)
        d_hidden, grads["out.W"], grads["out.b"] = sn.dense_backward(d_change.reshape(B, -1), c_out)   # (B, H)
        dx = np.zeros((B, W, d_hidden.shape[-1]), dtype=d_prediction.dtype)
        dx[:, -1] = d_hidden                                       # only the last step was read out
        for i in reversed(range(len(caches))):
            dx, grads[f"lstm{i}.Wx"], grads[f"lstm{i}.Wh"], grads[f"lstm{i}.b"] = lstm_backward(dx, caches[i])
        d_window = dx.reshape(B, W, N, D) / scales.std             # (B, W, N, 4)
        d_window[:, -1, graph.agents] += d_last                    # the residual: last state + change
        return d_window, grads


# ---- 3. NRI's two new pieces: sampling edge types, and the KL term -----------------------------
#
# Kipf et al.'s NRI infers, for every edge, a distribution q over K edge types from the observed
# trajectories, samples one type per edge with the Gumbel-softmax trick, and adds to the
# reconstruction loss the KL divergence from q to a prior. Both are written out here, forward
# beside backward; the encoder and the decoder that use them come next (issue 12).

def gumbel_noise(rng, shape, dtype=np.float64):
    """Samples of the Gumbel(0, 1) distribution, -log(-log u), u uniform in (0, 1)."""
    u = rng.uniform(np.finfo(np.float64).tiny, 1.0, size=shape)
    return (-np.log(-np.log(u))).astype(dtype)


def softmax(z):
    """Softmax over the last axis, shifted by its maximum so that exp cannot overflow."""
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def gumbel_softmax_forward(logits, noise, tau=0.5, hard=False):
    """logits (..., K) and the caller's Gumbel noise (..., K) -> edge-type weights (..., K), cache.

    y = softmax((logits + noise) / tau): a differentiable stand-in for a sample of the categorical
    softmax(logits), nearly one-hot for small tau. hard=True gives the one-hot of y's largest entry
    forward and y's gradient backward (straight-through), as NRI's reported runs do.
    """
    y = softmax((logits + noise) / tau)
    out = y
    if hard:
        out = (y == y.max(axis=-1, keepdims=True)).astype(y.dtype)
    return out, (y, tau)


def gumbel_softmax_backward(d_out, cache):
    """d_out (..., K) -> d_logits (..., K): the softmax's backward, y (d - <d, y>), over tau.
    Straight-through for hard samples: the same, as if the soft y had been used."""
    y, tau = cache
    return y * (d_out - (d_out * y).sum(axis=-1, keepdims=True)) / tau


def kl_forward(logits, log_prior=None):
    """The mean over rows of KL(q || prior), q = softmax(logits) (..., K); the prior is uniform
    unless log_prior (K,) is given. -> (value, cache). NRI divides its sum by (nodes x batch);
    the caller scales this mean as it needs."""
    K = logits.shape[-1]
    log_prior = np.full(K, -np.log(K)) if log_prior is None else np.asarray(log_prior)
    shifted = logits - logits.max(axis=-1, keepdims=True)
    log_q = shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))   # log-softmax, stable
    q = np.exp(log_q)
    per_row = (q * (log_q - log_prior)).sum(axis=-1)               # (...,)
    return float(per_row.mean()), (q, log_q - log_prior, per_row)


def kl_backward(d_value, cache):
    """d_value (a number) -> d_logits (..., K): dKL/dl_j = q_j (r_j - sum_k q_k r_k), r = log q - log p."""
    q, ratio, per_row = cache
    return d_value / per_row.size * q * (ratio - per_row[..., None])


# ---- 4. The ladder of Table II: configurations of SwarmNet -------------------------------------

# Adam's rate in Kipf et al.'s NRI code, and the length of its decoder's free-running segments.
NRI_LR, NRI_SEGMENT = 5e-4, 10


def nri_training(config):
    """One stage at horizon NRI_SEGMENT with the training work of `config`'s curriculum."""
    work = sum(h * e for h, e in zip(config.horizons, config.epochs))   # window-steps per window
    return dict(horizons=(NRI_SEGMENT,), epochs=(max(1, round(work / NRI_SEGMENT)),),
                batch=(config.batch[-1],), lr=(NRI_LR,))


# Each --arch as a function of the base configuration (NRI's epochs depend on its curriculum).
ARCHS = {
    "lstm": lambda c: LSTMConfig(**dataclasses.asdict(c)),
    "decoder": lambda c: dataclasses.replace(c, conv=(), context=False, **nri_training(c)),
    "decoder-context": lambda c: dataclasses.replace(c, conv=(), **nri_training(c)),
    "decoder-conv": lambda c: dataclasses.replace(c, context=False, **nri_training(c)),
    "decoder-conv-context": lambda c: dataclasses.replace(c, **nri_training(c)),
    "swarmnet": lambda c: c,
    "swarmnet-no-context": lambda c: dataclasses.replace(c, context=False),
}
# The kinds of model a checkpoint may hold, by Config.ARCH.
KINDS = {sn.Config.ARCH: sn.Config, LSTMConfig.ARCH: LSTMConfig}


def arch_config(arch, base=sn.CONFIGS["default"], lstm_hidden=None):
    """The configuration of `arch` built on `base` (and the LSTM's widths, if given)."""
    if arch not in ARCHS:
        raise ValueError(f"--arch {arch!r}: expected one of {', '.join(ARCHS)}")
    config = ARCHS[arch](base)
    if lstm_hidden is not None:
        if arch != "lstm":
            raise ValueError(f"--lstm-hidden is the LSTM's; --arch {arch} has none")
        if not lstm_hidden or min(lstm_hidden) < 1:
            raise ValueError(f"--lstm-hidden {' '.join(map(str, lstm_hidden))}: expected widths >= 1")
        config = dataclasses.replace(config, hidden=tuple(lstm_hidden))
    return config.check()


def describe(config):
    """A configuration in words: what it reads, whether it has context, how it is trained."""
    if isinstance(config, LSTMConfig):
        encoder = f"LSTM {'-'.join(map(str, config.hidden))} over {config.window} states of the whole swarm"
    elif config.conv:
        encoder = f"Conv1D {'-'.join(map(str, config.conv))} over {config.window} states"
    else:
        encoder = "last state only"
    context = "goal and obstacles as context" if config.context else "no context"
    if isinstance(config, LSTMConfig):
        context = "goal and obstacles in its input"
    curriculum = ("curriculum (horizon:epochs) " + ", ".join(f"{h}:{e}" for h, e in zip(config.horizons, config.epochs))
                  if len(config.horizons) > 1 else f"{config.epochs[0]} epochs at horizon {config.horizons[0]}")
    return f"{encoder}; {context}; {curriculum}; lr {', '.join(map(str, config.lr))}"


# ---- 5. Command line ----------------------------------------------------------------------------

def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["archs"]:
        for arch in ARCHS:
            print(f"{arch:22s} {describe(arch_config(arch))}")
        return 0
    own = argparse.ArgumentParser(prog="baselines.py train", add_help=False, allow_abbrev=False)
    own.add_argument("--arch", help=f"the model: {', '.join(ARCHS)} (`python baselines.py archs` says what each is)")
    own.add_argument("--lstm-hidden", type=int, nargs="+", help="the LSTM's layer widths (default 256)")
    mine, rest = own.parse_known_args(argv[1:])
    if argv[:1] == ["train"] and "--resume" not in rest:
        if "-h" in rest or "--help" in rest:
            own.print_help()
            print("\nand every option of swarmnet.py train, which apply on top of the --arch:\n")
            return sn.main(argv, kinds=KINDS, prog="baselines.py")
        if mine.arch is None:
            raise SystemExit(f"baselines.py train: expected --arch and one of {', '.join(ARCHS)}")
        try:
            configs = {name: arch_config(mine.arch, base, mine.lstm_hidden) for name, base in sn.CONFIGS.items()}
        except ValueError as err:
            raise SystemExit(f"baselines.py train: {err}") from None
        return sn.main(argv[:1] + rest, configs=configs, kinds=KINDS, prog="baselines.py")
    if mine.arch is not None or mine.lstm_hidden is not None:
        raise SystemExit("baselines.py: --arch and --lstm-hidden belong to `train` (a checkpoint knows its own "
                         "configuration; `--resume` goes on with it)")
    return sn.main(argv, kinds=KINDS, prog="baselines.py")


if __name__ == "__main__":
    sys.exit(main())
