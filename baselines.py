"""baselines.py: the rivals and ablations of the paper's Tables I and II, built from swarmnet.py.

    python baselines.py train --arch decoder --data boids.npz --out decoder.npz [swarmnet.py train's flags]
    python baselines.py train --arch nri --edge-types 4 [--soft] ...  |  --arch lstm [--lstm-hidden 256]
    python baselines.py eval --model decoder.npz --data boids.npz --steps 5 40     # as swarmnet.py eval
    python baselines.py archs                                                       # what each --arch is
    python baselines.py edges --model nri.npz --data chaser.npz                     # NRI's edge accuracy
    python baselines.py probe --data chaser.npz --encoder-window 20                 # ... its ceiling

The ladder of Table II (ARCHS, from decoder to swarmnet) is a set of configurations of swarmnet.py's own
model, each rung changing one of the paper's three ideas; Table I's LSTM and Kipf's NRI are Config subclasses
whose methods the shared rollout and training call (docs/baselines.md). swarmnet.py never imports this file."""
import dataclasses
import json
import sys
import typing

import numpy as np

import cli
import episodes as ep
import evaluation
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

def lstm_forward(x, Wx, Wh, b):
    """x (B, T, C), Wx (C, 4H), Wh (H, 4H), b (4H,) -> every step's hidden state (B, T, H), cache.
    The state starts at zero; x @ Wx is one product for all steps, only h_{t-1} @ Wh waits."""
    B, T, _ = x.shape
    H = Wh.shape[0]
    from_inputs = sn.matmul_last(x, Wx) + b                        # (B, T, 4H)
    h, c = np.zeros((B, H), dtype=x.dtype), np.zeros((B, H), dtype=x.dtype)
    hs, steps = np.empty((B, T, H), dtype=x.dtype), []
    for t in range(T):
        gates = from_inputs[:, t] + h @ Wh                         # (B, 4H)
        i, f, o = np.split(0.5 * (np.tanh(0.5 * gates[:, :3 * H]) + 1), 3, axis=1)   # sigmoid, tanh form: no overflow
        g = np.tanh(gates[:, 3 * H:])
        c_next = f * c + i * g                                     # (B, H)
        tanh_c = np.tanh(c_next)
        steps.append((i, f, o, g, c, h, tanh_c))
        c, h = c_next, o * tanh_c
        hs[:, t] = h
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

# Both baselines read the states as they are: their checks refuse SwarmNet's --centre and --geometry rather than
# ignore them.
SWARMNET_ONLY = [(name, lambda on: not on, "False (SwarmNet's option)") for name in ("centre", "geometry")]


@dataclasses.dataclass(frozen=True)
class LSTMConfig(sn.Config):
    """Table I's LSTM: stacked layers over the swarm's flattened states, SwarmNet's read-out of the last
    hidden state; graph-blind, so tied to the `nodes` it was trained on (conv, edge, node, aggregation unused)."""
    ARCH: typing.ClassVar[str] = "lstm"
    LABEL: typing.ClassVar[str] = "LSTM"
    hidden: tuple = (256,)            # widths of the stacked LSTM layers (--lstm-hidden)
    steps: int = 7                    # the window it reads: SwarmNet's 7
    nodes: tuple = ()                 # node kinds (ep.AGENT, GOAL, OBSTACLE) of its swarm, in order

    @property
    def window(self):
        return self.steps

    def check(self):
        super().check()
        return sn.check_fields(self, [("hidden", lambda h: sn.widths(h, 1), "one or more LSTM widths >= 1"),
                                      ("steps", lambda s: sn.whole(s) and s >= 1, "a whole number of steps >= 1"),
                                      *SWARMNET_ONLY])

    @property
    def agents(self):
        return sum(kind == ep.AGENT for kind in self.nodes)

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
        layouts = {tuple(int(k) for k in kinds) for one in files for kinds in sn.node_kinds(one)}
        if len(layouts) > 1:
            counts = sorted({sum(k == ep.AGENT for k in kinds) for kinds in layouts})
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


# ---- 3. Kipf's NRI: sampled edge types, the KL term, the encoder and the decoder ---------------
#
# Kipf et al.'s NRI infers, for every edge, a distribution q over K edge types from the observed
# trajectories, samples one type per edge with the Gumbel-softmax trick, and adds to the
# reconstruction loss the KL divergence from q to a prior. Both are written out here, forward
# beside backward, then the encoder and the decoder that use them.

def gumbel_noise(rng, shape, dtype=np.float64):
    """Samples of the Gumbel(0, 1) distribution, -log(-log u), u uniform in (0, 1)."""
    u = rng.uniform(np.finfo(np.float64).tiny, 1.0, size=shape)
    return (-np.log(-np.log(u))).astype(dtype)


def softmax(z):
    """Softmax over the last axis, shifted by its maximum so that exp cannot overflow."""
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def gumbel_softmax_forward(logits, noise, tau=0.5, hard=False):
    """logits, the caller's Gumbel noise (..., K) -> y = softmax((logits + noise) / tau) (..., K), cache: a
    differentiable categorical sample; hard=True gives y's one-hot (straight-through), as NRI's runs."""
    y = softmax((logits + noise) / tau)
    return ((y == y.max(axis=-1, keepdims=True)).astype(y.dtype) if hard else y), (y, tau)


def gumbel_softmax_backward(d_out, cache):
    """d_out (..., K) -> d_logits (..., K): the softmax's backward, y (d - <d, y>), over tau.
    Straight-through for hard samples: the same, as if the soft y had been used."""
    y, tau = cache
    return y * (d_out - (d_out * y).sum(axis=-1, keepdims=True)) / tau


def kl_forward(logits, log_prior=None):
    """The mean over rows of KL(q || prior), q = softmax(logits) (..., K), the prior uniform unless
    log_prior (K,) is given. -> (value, cache)."""
    log_prior = -np.log(logits.shape[-1]) if log_prior is None else np.asarray(log_prior)
    shifted = logits - logits.max(axis=-1, keepdims=True)
    log_q = shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))   # log-softmax, stable
    q = np.exp(log_q)
    per_row = (q * (log_q - log_prior)).sum(axis=-1)               # (...,)
    return float(per_row.mean()), (q, log_q - log_prior, per_row)


def kl_backward(d_value, cache):
    """d_value (a number) -> d_logits (..., K): dKL/dl_j = q_j (r_j - sum_k q_k r_k), r = log q - log p."""
    q, ratio, per_row = cache
    return d_value / per_row.size * q * (ratio - per_row[..., None])


def full_graph(graph, N, dtype=np.float64):
    """NRI's graph: an edge into every agent from every other node, all of type 3 in a swarmnet.Graph
    (their types are what NRI infers), its matrices in `dtype` (float32 training stays float32)."""
    kinds = np.full(N, ep.GOAL)
    kinds[graph.obstacles], kinds[graph.agents] = ep.OBSTACLE, ep.AGENT
    into_agent = (kinds == ep.AGENT)[None, :] & ~np.eye(N, dtype=bool)   # [src, dst]
    return sn.Graph.build(kinds, np.where(into_agent, 3, 0), dtype=dtype)


@dataclasses.dataclass(frozen=True)
class NRIConfig(sn.Config):
    """Kipf et al.'s Neural Relational Inference (Table I's "Kipf's GNN", docs/baselines.md): from the first
    window the encoder gives logits over `types` for every edge into an agent; one type per edge, drawn by the
    Gumbel-softmax (the most likely at evaluation), weighs its messages in Kipf's decoder for the whole rollout;
    the loss adds kl_weight x KL to the prior. Unlike NRI's, the encoder reads only the past, as predicting does."""
    ARCH: typing.ClassVar[str] = "nri"
    LABEL: typing.ClassVar[str] = "NRI"
    types: int = 4                    # edge types (the authors' 4 on Boids; 2 on chaser)
    encoder: tuple = (256, 256)       # widths of each of the encoder's four MLPs (NRI's: 256, 256)
    tau: float = 0.5                  # the Gumbel-softmax temperature (NRI's)
    hard: bool = True                 # one-hot samples forward, soft gradients backward
    kl_weight: float = 1e-3           # the KL term's weight against the normalised MSE
    steps: int = 7                    # the encoder's window: the decoder's input window
    conv: tuple = ()                  # the decoder is Markovian
    skip_first: bool = False          # type 0 means "no edge": it carries no message
    prior: tuple = ()                 # the prior over the types; () = uniform

    @property
    def log_prior(self):
        return np.log(np.asarray(self.prior, dtype=np.float64)) if self.prior else None

    @property
    def message_types(self):
        """The types that carry a message (all but type 0 if skip_first)."""
        return range(1 if self.skip_first else 0, self.types)

    @property
    def window(self):
        return self.steps

    def check(self):
        super().check()
        prior = lambda p: p == () or (isinstance(p, tuple) and len(p) == self.types
                                      and all(sn.number(x) and x > 0 for x in p) and abs(sum(p) - 1) < 1e-6)
        return sn.check_fields(self, [
            ("aggregation", lambda a: a != "attention", "sum or mean (NRI has no attention)"),
            *SWARMNET_ONLY,
            ("types", lambda k: sn.whole(k) and k >= 2, "a whole number of edge types >= 2"),
            ("encoder", lambda e: sn.widths(e, 1), "one or more widths >= 1"),
            ("tau", lambda t: sn.number(t) and t > 0, "a temperature > 0"),
            ("kl_weight", lambda w: sn.number(w) and w >= 0, "a number >= 0"),
            ("conv", lambda c: c == (), "none (NRI's decoder is Markovian)"),
            ("steps", lambda s: sn.whole(s) and s >= 1, "the encoder's window, a whole number >= 1"),
            ("prior", prior, f"{self.types} probabilities > 0 (one per edge type) that sum to 1")])

    def layout(self):
        layout = {}

        def mlp(prefix, width, widths):
            for i, hidden in enumerate(widths):
                layout[f"{prefix}.{i}.W"], layout[f"{prefix}.{i}.b"] = ((width, hidden), width), ((hidden,), width)
                width = hidden
            return width

        H = mlp("enc1", 4 * self.steps, self.encoder)              # each node's window, flattened
        # enc2 reads [sender, receiver] per edge, enc3 each agent's mean of those, enc4 [sender, receiver, skip]
        for prefix, fan_in in (("enc2", 2 * H), ("enc3", H), ("enc4", 3 * H)):
            mlp(prefix, fan_in, self.encoder)
        layout["enc.out.W"], layout["enc.out.b"] = ((H, self.types), H), ((self.types,), H)
        for k in self.message_types:
            width = mlp(f"edge_type{k}", 2 * 4, self.edge)         # [x_src, x_dst]
        width = mlp("node", 4 + width, self.node)
        layout["out.W"], layout["out.b"] = ((width, 4), width), ((4,), width)
        return layout

    # -- the encoder: the first window -> logits over edge types for every edge into an agent --

    def rollout_begin(self, window, params, graph, scales, rng=None, active=False):
        full = full_graph(graph, window.shape[2], window.dtype)
        logits, c_encoder = encoder_forward(window, params, self, full, scales)      # (B, E, K)
        noise = gumbel_noise(rng, logits.shape, logits.dtype) if rng is not None else np.zeros_like(logits)
        edges, c_gumbel = gumbel_softmax_forward(logits, noise, self.tau, self.hard)  # (B, E, K)
        return NRIDecoder(self, full, edges), (c_encoder, c_gumbel, logits)

    def rollout_begin_backward(self, d_window, grads, cache, d_penalty=0.0):
        c_encoder, c_gumbel, logits = cache
        d_logits = gumbel_softmax_backward(grads.pop("nri.edges"), c_gumbel)   # the edges' grads, summed over steps
        if d_penalty and self.kl_weight:
            d_logits = d_logits + kl_backward(d_penalty * self.kl_weight, kl_forward(logits, self.log_prior)[1])
        d_window_encoder, encoder_grads = encoder_backward(d_logits, c_encoder)
        grads.update(encoder_grads)
        return d_window + d_window_encoder, grads

    def penalty(self, cache):
        return self.kl_weight * kl_forward(cache[2], self.log_prior)[0] if self.kl_weight else 0.0


def _named_grads(prefix, layer_grads):
    """An MLP's [(dW, db)] (sn.mlp_backward) named like its weights: {prefix.i.W: dW, prefix.i.b: db}."""
    return {f"{prefix}.{i}.{part}": grad for i, pair in enumerate(layer_grads) for part, grad in zip("Wb", pair)}


def encoder_forward(window, params, config, full, scales):
    """window (B, W, N, 4) -> logits (B, E, K) over edge types of every edge of `full`, cache."""
    B, W, N, D = window.shape
    depth = len(config.encoder)
    x = ((window - scales.mean) / scales.std).transpose(0, 2, 1, 3).reshape(B, N, W * D)   # (B, N, W*4)
    nodes, c1 = sn.mlp_forward(x, sn.mlp_layers(params, "enc1", depth))                     # (B, N, H)
    skip, c2 = sn.messages_forward(nodes, nodes[:, full.agents], sn.mlp_layers(params, "enc2", depth), full, 3)
    into, c_mean = sn.gather_forward(skip, full, 3, "mean")                               # (B, A, H)
    gathered = np.zeros((B, N, into.shape[-1]), dtype=into.dtype)
    gathered[:, full.agents] = into                                # goals and obstacles receive nothing
    nodes2, c3 = sn.mlp_forward(gathered, sn.mlp_layers(params, "enc3", depth))             # (B, N, H)
    # [sender, receiver, skip] @ W = sender @ W_s + receiver @ W_r + skip @ W_k, the first two on nodes
    (W4, b4), *rest = sn.mlp_layers(params, "enc4", depth)
    H = nodes2.shape[-1]
    from_src, c_src = sn.dense_forward(nodes2, W4[:H], b4)                                 # (B, N, H1)
    from_dst = sn.matmul_last(nodes2[:, full.agents], W4[H:2 * H])                         # (B, A, H1)
    from_skip = sn.matmul_last(skip, W4[2 * H:])                                           # (B, E, H1)
    pre = full.from_sources(from_src, 3) + full.from_destinations(from_dst, 3) + from_skip
    hidden, c_relu = sn.relu_forward(pre)
    edges, c4 = sn.mlp_forward(hidden, rest)                                               # (B, E, H)
    logits, c_out = sn.dense_forward(edges, params["enc.out.W"], params["enc.out.b"])      # (B, E, K)
    return logits, (window.shape, scales, full, depth, c1, c2, c_mean, c3, c_src, nodes2, W4, skip, c_relu, c4, c_out)


def encoder_backward(d_logits, cache):
    """d_logits (B, E, K) -> d_window (B, W, N, 4), the encoder's grads."""
    (B, W, N, D), scales, full, depth, c1, c2, c_mean, c3, c_src, nodes2, W4, skip, c_relu, c4, c_out = cache
    grads = {}
    d_edges, grads["enc.out.W"], grads["enc.out.b"] = sn.dense_backward(d_logits, c_out)
    d_hidden, rest_grads = sn.mlp_backward(d_edges, c4)
    d_pre = sn.relu_backward(d_hidden, c_relu)                                             # (B, E, H1)
    H = nodes2.shape[-1]
    d_from_src, d_from_dst = full.sources_backward(d_pre, 3), full.destinations_backward(d_pre, 3)
    d_nodes2, dW_src, db4 = sn.dense_backward(d_from_src, c_src)                           # (B, N, H)
    d_nodes2[:, full.agents] += sn.matmul_last(d_from_dst, W4[H:2 * H].T)
    agents2 = nodes2[:, full.agents]
    dW_dst = agents2.reshape(-1, H).T @ d_from_dst.reshape(-1, W4.shape[1])
    d_skip = sn.matmul_last(d_pre, W4[2 * H:].T)                                           # (B, E, H)
    dW_skip = skip.reshape(-1, H).T @ d_pre.reshape(-1, W4.shape[1])
    enc4 = [(np.concatenate([dW_src, dW_dst, dW_skip]), db4)] + rest_grads
    d_gathered, enc3 = sn.mlp_backward(d_nodes2, c3)
    d_skip = d_skip + sn.gather_backward(d_gathered[:, full.agents], c_mean)[0]
    dh, dh_agents, enc2, _ = sn.messages_backward(d_skip, c2)
    dh[:, full.agents] += dh_agents
    dx, enc1 = sn.mlp_backward(dh, c1)                                                     # (B, N, W*4)
    grads.update({**_named_grads("enc1", enc1), **_named_grads("enc2", enc2), **_named_grads("enc3", enc3),
                  **_named_grads("enc4", enc4)})
    d_window = dx.reshape(B, N, W, D).transpose(0, 2, 1, 3) / scales.std                   # (B, W, N, 4)
    return d_window, grads


class NRIDecoder:
    """NRI's decoder for one rollout's sampled edges (B, E, K); its backward hands their gradient
    back as the pseudo-weight "nri.edges", which the rollout sums over the steps like a weight's."""

    def __init__(self, config, full, edges):
        self.config, self.full, self.edges = config, full, edges

    def step_forward(self, window, params, graph, scales, rng=None, active=False):
        config, full, edges = self.config, self.full, self.edges
        x = (window[:, -1] - scales.mean) / scales.std             # (B, N, 4): Markovian
        total, c_types = 0, []
        for k in config.message_types:
            layers = sn.mlp_layers(params, f"edge_type{k}", len(config.edge))
            messages, c = sn.messages_forward(x, x[:, full.agents], layers, full, 3)     # (B, E, H)
            total = total + messages * edges[..., k:k + 1]
            c_types.append((c, messages))
        gathered, c_gather = sn.gather_forward(total, full, 3, config.aggregation)       # (B, A, H)
        decoder_in = np.concatenate([x[:, full.agents], gathered], axis=-1)              # (B, A, 4 + H)
        hidden, c_node = sn.mlp_forward(decoder_in, sn.mlp_layers(params, "node", len(config.node)))
        change, c_out = sn.dense_forward(hidden, params["out.W"], params["out.b"])       # (B, A, 4)
        prediction = sn.readout_forward(window[:, -1, full.agents], change, config, scales)
        return prediction, (window.shape, c_types, c_gather, c_node, c_out, scales)

    def step_backward(self, d_prediction, cache):
        config, full, edges = self.config, self.full, self.edges
        (B, W, N, D), c_types, c_gather, c_node, c_out, scales = cache
        grads = {}
        d_last, d_change = sn.readout_backward(d_prediction, config, scales)
        d_hidden, grads["out.W"], grads["out.b"] = sn.dense_backward(d_change, c_out)
        d_decoder_in, node_grads = sn.mlp_backward(d_hidden, c_node)
        grads.update(_named_grads("node", node_grads))
        dx = np.zeros((B, N, D), dtype=d_prediction.dtype)
        dx[:, full.agents] = d_decoder_in[..., :D]
        d_total, _ = sn.gather_backward(d_decoder_in[..., D:], c_gather)                 # (B, E, H)
        grads["nri.edges"] = np.zeros_like(edges)
        for k, (c, messages) in zip(config.message_types, c_types):
            grads["nri.edges"][..., k] = (d_total * messages).sum(axis=-1)
            dh, dh_agents, layer_grads, _ = sn.messages_backward(d_total * edges[..., k:k + 1], c)
            dh[:, full.agents] += dh_agents
            dx += dh
            grads.update(_named_grads(f"edge_type{k}", layer_grads))
        d_window = np.zeros((B, W, N, D), dtype=d_prediction.dtype)
        d_window[:, -1] = dx / scales.std
        d_window[:, -1, full.agents] += d_last                     # the residual: last state + change
        return d_window, grads


class EdgeTruth:
    """A file's states and its true graph, edge by edge of NRI's full graph: a chaser file's
    `chase_graph` (its edge_type lets everyone see everyone), else the file's edge_type."""

    def __init__(self, data):
        self.states = np.asarray(data["states"], dtype=np.float32)
        E, _, N, _ = self.states.shape
        kinds = np.unique(sn.node_kinds(data), axis=0)
        if len(kinds) > 1:
            raise ValueError(f"edge accuracy: expected one node layout, these episodes have {len(kinds)}")
        self.graph = sn.Graph.build(kinds[0], ep.edge_types(kinds[0]))
        self.full = full_graph(self.graph, N, np.float32)
        if "chase_graph" in data:                                  # (E, A, A) [target, chaser]
            self.truth = np.zeros((E, N, N), dtype=np.int8)
            self.truth[np.ix_(range(E), self.graph.agents, self.graph.agents)] = np.asarray(data["chase_graph"])
        else:
            self.truth = np.broadcast_to(np.asarray(data["edge_type"]), (E, N, N))

    def of_windows(self, index):
        """Whether each edge of the full graph is a true edge, for windows `index` (B, 2): (B, E_full)."""
        return self.truth[index[:, 0]][:, self.full.src[3], self.full.agents[self.full.dst[3]]] != 0


def edge_accuracy(model, data, episodes, batch=512):
    """How often NRI's most likely edge types, on every window of `episodes`, match the data's true
    graph (EdgeTruth), under the best assignment of the arbitrary type labels to the two classes.
    -> {"accuracy", "windows", "edges", "true_share", "majority" (always the larger class), "counts"}."""
    config = model.config
    if not isinstance(config, NRIConfig):
        raise ValueError(f"edge accuracy is NRI's: this checkpoint holds a '{config.ARCH}' model, which is "
                         f"given its edges (train one with `baselines.py train --arch nri`)")
    truth = EdgeTruth(data)
    index = sn.window_index(np.asarray(episodes), truth.states.shape[1], config.window, 1)
    counts = np.zeros((config.types, 2))
    for start in range(0, len(index), batch):
        part = index[start:start + batch]
        window, _ = sn.gather(truth.states, part, config.window, 1)
        _, (_, _, logits) = config.rollout_begin(window, model.params, truth.graph, model.scales)   # (B, E_full, K)
        np.add.at(counts, (logits.argmax(axis=-1).ravel(), truth.of_windows(part).ravel().astype(int)), 1)
    total = counts.sum()
    # Each type to the class it agrees with most, the best assignment (two types may share a class).
    accuracy = counts.max(axis=1).sum() / total
    true_share = counts[:, 1].sum() / total
    return {"accuracy": float(accuracy), "windows": len(index), "edges": int(total),
            "true_share": float(true_share), "majority": float(max(true_share, 1 - true_share)),
            "counts": counts.astype(int).tolist()}


def edge_probe(data, config, iterations=500, batch=128, lr=5e-4, seed=0, log=print):
    """NRI's encoder trained *with* the answer (cross-entropy against EdgeTruth on training windows),
    then its edge accuracy on up to 2,000 validation windows: the ceiling for an NRI trained
    without it. -> {"accuracy", "majority", "iterations", "loss"}."""
    config = dataclasses.replace(config, types=2).check()
    truth = EdgeTruth(data)
    E, T = truth.states.shape[:2]
    split = sn.split_episodes(E, 0)
    scales = sn.measure_scales(data, split["train"])
    rng = np.random.default_rng(seed)
    params = {k: v for k, v in sn.init_params(config, rng).items() if k.startswith("enc")}
    train, val = (sn.window_index(split[k], T, config.window, 1) for k in ("train", "val"))
    val = val[np.random.default_rng([seed, 1]).permutation(len(val))[:2000]]
    adam, loss = {}, np.nan

    def accuracy(index):
        window, _ = sn.gather(truth.states, index, config.window, 1)
        logits, _ = encoder_forward(window, params, config, truth.full, scales)
        return float((logits.argmax(-1) == truth.of_windows(index)).mean())

    for step in range(1, iterations + 1):
        part = train[rng.integers(0, len(train), batch)]
        window, _ = sn.gather(truth.states, part, config.window, 1)
        logits, cache = encoder_forward(window, params, config, truth.full, scales)    # (B, E, 2)
        q = softmax(logits.astype(np.float64))
        target = np.eye(2)[truth.of_windows(part).astype(int)]
        loss = float(-np.mean(np.sum(target * np.log(q + 1e-12), axis=-1)))
        _, grads = encoder_backward(((q - target) / (q.shape[0] * q.shape[1])).astype(np.float32), cache)
        sn.adam_update(params, grads, adam, lr)
        if step % 100 == 0 or step == iterations:
            log(f"step {step}/{iterations}: cross-entropy {loss:.4f}, validation edge accuracy {accuracy(val):.4f}")
    share = float(np.mean(truth.of_windows(val)))
    return {"accuracy": accuracy(val), "majority": max(share, 1 - share), "iterations": iterations, "loss": loss}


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
    "nri": lambda c: NRIConfig(**{**dataclasses.asdict(c), "conv": (), **nri_training(c)}),
    "lstm": lambda c: LSTMConfig(**dataclasses.asdict(c)),
    "decoder": lambda c: dataclasses.replace(c, conv=(), context=False, **nri_training(c)),
    "decoder-context": lambda c: dataclasses.replace(c, conv=(), **nri_training(c)),
    "decoder-conv": lambda c: dataclasses.replace(c, context=False, **nri_training(c)),
    "decoder-conv-context": lambda c: dataclasses.replace(c, **nri_training(c)),
    "swarmnet": lambda c: c,
    "swarmnet-no-context": lambda c: dataclasses.replace(c, context=False),
}
# The kinds of model a checkpoint may hold, by Config.ARCH.
KINDS = {sn.Config.ARCH: sn.Config, LSTMConfig.ARCH: LSTMConfig, NRIConfig.ARCH: NRIConfig}


# NRI's command-line options, as {flag: the NRIConfig field it sets}.
NRI_FLAGS = {"--edge-types": "types", "--soft": "hard", "--encoder-window": "steps", "--skip-first": "skip_first",
             "--prior": "prior"}


def arch_config(arch, base=sn.CONFIGS["default"], lstm_hidden=None, nri=None):
    """The configuration of `arch` built on `base`: the LSTM's widths if given, and NRI's fields
    in `nri` ({field: value}, e.g. {"types": 2, "hard": False}; see NRI_FLAGS)."""
    if arch not in ARCHS:
        raise ValueError(f"--arch {arch!r}: expected one of {', '.join(ARCHS)}")
    if nri and arch != "nri":
        raise ValueError(f"{', '.join(NRI_FLAGS)} are NRI's; --arch {arch} has none")
    if lstm_hidden is not None and arch != "lstm":
        raise ValueError(f"--lstm-hidden is the LSTM's; --arch {arch} has none")
    given = {**(nri or {}), **({} if lstm_hidden is None else {"hidden": tuple(lstm_hidden)})}
    try:
        return dataclasses.replace(ARCHS[arch](base), **given).check()
    except sn.ConfigError as err:          # the flag that set the field, as swarmnet.py's train names its own
        flag = {"hidden": "--lstm-hidden", **{field: flag for flag, field in NRI_FLAGS.items()}}.get(err.field)
        if err.field not in given or flag is None:
            raise
        shown = " ".join(map(str, given[err.field])) if isinstance(given[err.field], tuple) else given[err.field]
        raise ValueError(f"{flag} {shown}: expected {err.expected}") from None


def describe(config):
    """A configuration in words: what it reads, whether it has context, how it is trained."""
    if isinstance(config, NRIConfig):
        prior = "prior " + "/".join(map(str, config.prior)) if config.prior else "uniform prior"
        encoder = (f"an encoder over {config.window} states infers {config.types} edge types per edge "
                   f"({'hard' if config.hard else 'soft'} Gumbel-softmax, tau {config.tau}, KL weight "
                   f"{config.kl_weight} to a {prior}{', type 0 = no edge' if config.skip_first else ''}); "
                   f"Kipf's decoder on the last state")
        context = "goal and obstacles are senders whose edges it infers"
    elif isinstance(config, LSTMConfig):
        encoder = f"LSTM {'-'.join(map(str, config.hidden))} over {config.window} states of the whole swarm"
        context = "goal and obstacles in its input"
    else:
        conv = "-".join(map(str, config.conv))
        encoder = f"Conv1D {conv} over {config.window} states" if config.conv else "last state only"
        encoder += ", positions about the swarm's centre" if config.centre else ""
        encoder += ", each edge's geometry" if config.geometry else ""
        context = "goal and obstacles as context" if config.context else "no context"
    curriculum = ("curriculum (horizon:epochs) " + ", ".join(f"{h}:{e}" for h, e in zip(config.horizons, config.epochs))
                  if len(config.horizons) > 1 else f"{config.epochs[0]} epochs at horizon {config.horizons[0]}")
    return f"{encoder}; {context}; {curriculum}; lr {', '.join(map(str, config.lr))}"


# ---- 5. Command line ----------------------------------------------------------------------------

def _own_flags(train, sub):
    """baselines.py's own flags of swarmnet.py's train command, and its own commands: archs, edges, probe."""
    train.add_argument("--arch", help=f"the model: {', '.join(ARCHS)} (`python baselines.py archs` says what each is)")
    train.add_argument("--lstm-hidden", type=int, nargs="+", help="the LSTM's layer widths (default 256)")
    train.add_argument("--edge-types", type=int, help="NRI's number of edge types (default 4; 2 on chaser)")
    train.add_argument("--soft", action="store_const", const=False,
                       help="NRI: soft Gumbel-softmax samples (default: hard, straight-through)")
    train.add_argument("--encoder-window", type=int, help="NRI: the states its encoder reads (default 7)")
    train.add_argument("--skip-first", action="store_const", const=True,
                       help="NRI: edge type 0 means no edge and carries no message (NRI's --skip-first)")
    train.add_argument("--prior", type=float, nargs="+", help="NRI: the prior over the edge types (default uniform)")
    sub.add_parser("archs", help="what each --arch is")
    edges = sub.add_parser("edges", help="how often NRI's inferred edge types match the data's true graph")
    edges.add_argument("--model", required=True, help="an NRI checkpoint (baselines.py train --arch nri)")
    edges.add_argument("--data", required=True, help="episode file whose edge_type holds the true graph (e.g. chaser)")
    probe = sub.add_parser("probe", help="how well NRI's encoder reads the true graph when trained with it")
    probe.add_argument("--data", required=True, help="episode file with a true graph (e.g. chaser)")
    probe.add_argument("--encoder-window", type=int, default=NRIConfig.steps,
                       help="states it reads (default %(default)s)")
    probe.add_argument("--iterations", type=int, default=500, help="Adam steps of 128 windows (default 500)")
    probe.add_argument("--seed", type=int, default=0, help="seed of the weights and the batches (default 0)")
    for command in (edges, probe):
        command.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _nri_fields(args):
    """The NRIConfig fields that NRI's flags set ({field: value}; --soft gives hard=False)."""
    values = {field: getattr(args, flag[2:].replace("-", "_")) for flag, field in NRI_FLAGS.items()}
    return {field: tuple(value) if isinstance(value, list) else value for field, value in values.items()
            if value is not None}


def _arch_configs(args):
    """What --config names for `train`: each named configuration as --arch (as is with --resume, --init)."""
    if args.resume or args.init:
        if args.arch or args.lstm_hidden or _nri_fields(args):
            raise SystemExit("baselines.py: --arch, --lstm-hidden and NRI's flags make a new model; a checkpoint "
                             "given by --resume or --init knows its own configuration")
        return sn.CONFIGS
    if args.arch is None:
        raise SystemExit(f"baselines.py train: expected --arch and one of {', '.join(ARCHS)}")
    try:
        return {name: arch_config(args.arch, base, args.lstm_hidden, _nri_fields(args))
                for name, base in sn.CONFIGS.items()}
    except ValueError as err:
        raise SystemExit(f"baselines.py train: {err}") from None


def main(argv=None):
    parser, sub, train = cli.command_line("baselines.py")
    parser.description = ("The paper's rivals and ablations (the LSTM, Kipf's NRI, the decoder ladder): train with "
                          "--arch, then every command of swarmnet.py")
    _own_flags(train, sub)
    args = parser.parse_args(argv)
    if args.command == "archs":
        for arch in ARCHS:
            print(f"{arch:22s} {describe(arch_config(arch))}")
        return 0
    if args.command in ("edges", "probe"):
        return _report(args, {"edges": _edges_command, "probe": _probe_command}[args.command])
    if not args.demo and args.command is None:
        parser.error("nothing to do: give one of train, eval, predict, archs, edges, probe")
    configs = _arch_configs(args) if args.command == "train" else sn.CONFIGS
    return cli.run(args, train, configs, KINDS, "baselines.py")


def _report(args, command):
    """command(args, log) -> (result, summary), printed as one JSON object (--json) or as the summary."""
    try:
        result, summary = command(args, (lambda text: None) if args.json else print)
    except (ValueError, OSError) as err:
        print(f"baselines.py: error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else summary)
    return 0


def _edges_command(args, log):
    """`baselines.py edges --model NRI.npz --data FILE`: NRI's edge accuracy on the file's test
    episodes (all of them if it is not the model's training file)."""
    model, data = sn.load_checkpoint(args.model, KINDS), ep.load(args.data)
    result = edge_accuracy(model, data, evaluation.held_out_episodes(model, data, log))
    return result, (f"edge accuracy {result['accuracy']:.4f} on {result['edges']:,} edges of {result['windows']:,} "
                    f"windows (true edges {100 * result['true_share']:.1f}%; always guessing the larger class: "
                    f"{result['majority']:.4f}); inferred type x true class: {result['counts']}")


def _probe_command(args, log):
    """`baselines.py probe --data chaser.npz`: NRI's encoder trained with the true graph."""
    if args.encoder_window < 1 or args.iterations < 1 or args.seed < 0:
        raise ValueError("--encoder-window and --iterations: expected whole numbers >= 1, --seed >= 0")
    result = edge_probe(ep.load(args.data), NRIConfig(steps=args.encoder_window), args.iterations, seed=args.seed,
                        log=log)
    return result, (f"edge accuracy {result['accuracy']:.4f} with the answer given in training (always guessing "
                    f"the larger class: {result['majority']:.4f})")


if __name__ == "__main__":
    sys.exit(main())
