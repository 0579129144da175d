"""swarmnet.py: SwarmNet (Zhou et al., 2019) in NumPy, every backward pass written by hand.

Read it top to bottom: layers (each forward beside its backward) -> configuration -> the graph ->
the graph step -> rollout and backpropagation through time -> loss and Adam -> windows -> the
training loop. After it: what the loop reads (files, scales, swarm shapes, a batch of many graphs),
then resuming, fine-tuning and the checkpoint file. Evaluation is in evaluation.py, SwarmNet+'s
sampling in sampling.py, pictures in plots.py, speed in bench.py and the command line
(`python swarmnet.py --help`) in cli.py.

The network (paper Fig. 3): a Conv1D encoder over each node's window of W = 7 states, one message
MLP per edge type (goal -> agent, obstacle -> agent, agent -> agent) on [h_src, h_dst], a sum of
the messages into each agent, and a decoder from [last state, summed messages] to a change of
state, added to the last state. Predictions are fed back in to roll out many steps; training
backpropagates through the whole rollout with a curriculum of growing horizons.

What this adds to the paper, each explained where it is made (measured in docs/model.md): fixed
input and output scales, a learning rate per stage, the edge MLP's first layer applied to nodes
before edges, a mean or a learned attention over incoming edges beside the sum, batches whose
windows have different edges (BatchGraph), a kinematic read-out, input noise in training and
optional gradient clipping. A model of another kind (baselines.py) is a Config subclass with its
own `layout`, `step_forward` and `step_backward` (and `rollout_begin`).
"""
import dataclasses
import hashlib
import json
import time
import typing

import numpy as np

import episodes as ep


# Shape legend: B batch, W window (time steps in), P predicted steps, N nodes, A agents,
# E edges, D state (4: x, y, vx, vy), C channels, H hidden, K kernel, M any number of rows.

# ---- 1. Layers: each forward beside its backward -------------------------------------------------
#
# Every forward returns (out, cache); every backward takes (dout, cache) and returns the input
# gradient first, then the parameter gradients. Backwards never touch the weights: the optimizer
# does. No function casts: the result dtype is whatever NumPy gives for the dtypes passed in, so
# float32 inputs with float32 params stay float32 end to end.


def matmul_last(x, W):
    """x (..., C_in) @ W (C_in, C_out) -> (..., C_out) as ONE 2-D product.

    NumPy runs a 3-D @ 2-D product as a loop of small products over the leading axis, many times
    slower than the same product on the rows flattened into one matrix.
    """
    return (x.reshape(-1, x.shape[-1]) @ W).reshape(x.shape[:-1] + (W.shape[1],))


def column_sums(x):
    """x (M, C) -> (C,), the sum over rows, as a product with a vector of ones: BLAS does it
    about twice as fast as x.sum(axis=0) on the bias gradients here."""
    return np.ones(x.shape[0], dtype=x.dtype) @ x


def dense_forward(x, W, b):
    """Affine layer on the last axis: x (..., C_in), W (C_in, C_out), b (C_out,) -> out (..., C_out).

    Any leading axes (M rows, or B, N, E, ...) are carried through, so the same layer serves
    per-node and per-edge MLPs. The cache keeps x and W; the output is not needed for backward.
    """
    out = matmul_last(x, W)  # (..., C_out)
    out += b  # in place: no second (..., C_out) temporary for the bias
    return out, (x, W)


def dense_backward(dout, cache):
    """Gradients of the affine layer: dout (..., C_out) -> dx (..., C_in), dW (C_in, C_out), db (C_out,).

    Every leading row used the same W and b, so their gradients sum over all rows; flattening the
    leading axes turns that sum into a single 2-D matmul.
    """
    x, W = cache
    dx = matmul_last(dout, W.T)  # (..., C_in)
    dout2 = dout.reshape(-1, W.shape[1])  # (M, C_out)
    dW = x.reshape(-1, W.shape[0]).T @ dout2  # (C_in, C_out)
    db = column_sums(dout2)  # (C_out,)
    return dx, dW, db


def relu_forward(x, inplace=False):
    """ReLU, any shape: x (...) -> out (...), same shape and dtype.

    The cache is the mask x > 0, exactly where the gradient passes: a boolean array, a quarter of
    the output's bytes, and made once for forward and backward. `inplace=True` overwrites x (safe
    when x is a fresh temporary nobody else caches, e.g. the result of dense_forward).
    """
    mask = x > 0
    # x * mask rather than np.maximum(x, 0): the same values, and about twice as fast here.
    out = np.multiply(x, mask, out=x if inplace else None)
    return out, mask


def relu_backward(dout, cache, inplace=False):
    """ReLU gradient: dout (...) -> dx (...). Gradient flows only where the input was positive.

    `inplace=True` writes the result into dout, for a caller that made dout itself and needs it no
    more (a large fresh array costs page faults on first touch as well as memory).
    """
    mask = cache
    # A multiply by the mask is several times faster than np.where on large arrays.
    return np.multiply(dout, mask, out=dout if inplace else None)


def dropout_forward(x, p, rng, active):
    """Inverted dropout, any shape: x (...) -> out (...), each entry zeroed with probability p.

    Survivors are scaled by 1/(1-p) so the expected output equals x and inference needs no
    rescaling. The scaled mask is cached so backward reuses exactly the draw made here (and an
    MC-dropout sample is reproducible from its Generator). Inactive or p == 0: out is x itself and
    the cache is None, which marks a no-op for backward.
    """
    if not 0.0 <= p < 1.0:  # also rejects NaN
        raise ValueError(f"dropout probability p must be in [0, 1), got {p!r}")
    if not active or p == 0:
        return x, None
    if rng is None:
        raise ValueError("active dropout with p > 0 needs a numpy.random.Generator as rng")
    scale = x.dtype.type(1.0 / (1.0 - p))  # scalar of x's dtype, so float32 stays float32
    mask = (rng.random(x.shape, dtype=x.dtype) >= p) * scale  # (...) values 0 or 1/(1-p)
    return x * mask, mask


def dropout_backward(dout, cache):
    """Dropout gradient: dout (...) -> dx (...). Same mask and scale as the forward draw."""
    mask = cache
    if mask is None:
        return dout
    return dout * mask


def conv_time_forward(x, W, b):
    """1-D convolution along time, valid padding, stride 1, by im2col.

    x (M, T, C_in), W (K, C_in, C_out), b (C_out,) -> out (M, T-K+1, C_out) with
    out[m, t] = sum_k x[m, t+k] @ W[k] + b. Row (m, t) of `cols` holds the K input steps t..t+K-1
    laid end to end, which turns the whole convolution into one dense layer with K*C_in inputs, so
    all the work is a single matmul. The cols are cached because dW needs them.
    """
    M, T, C_in = x.shape
    K, _, C_out = W.shape
    if T < K:
        raise ValueError(f"conv_time needs at least K={K} time steps, got T={T}")
    T_out = T - K + 1
    # sliding_window_view is a view (M, T-K+1, C_in, K); swapping its last two axes puts each
    # step's channels together, k-major, to match the rows of W.reshape. Only reshape copies.
    steps = np.lib.stride_tricks.sliding_window_view(x, K, axis=1).transpose(0, 1, 3, 2)  # (M, T-K+1, K, C_in)
    cols = steps.reshape(M * T_out, K * C_in)  # (M*(T-K+1), K*C_in)
    out = (cols @ W.reshape(K * C_in, C_out)).reshape(M, T_out, C_out)  # (M, T-K+1, C_out)
    out += b
    return out, (cols, W, x.shape)


def conv_time_backward(dout, cache):
    """Gradients of conv_time: dout (M, T-K+1, C_out) -> dx (M, T, C_in), dW (K, C_in, C_out), db (C_out,).

    dW and db are the dense-layer gradients of the im2col form. Output step t read input steps
    t..t+K-1, so its row of dcols is added back onto those K steps: one contiguous block per row,
    a loop over the (few) output steps rather than over the K shifts.
    """
    cols, W, (M, T, C_in) = cache
    K, _, C_out = W.shape
    T_out = dout.shape[1]
    W_flat = W.reshape(K * C_in, C_out)  # (K*C_in, C_out)
    dout2 = dout.reshape(-1, C_out)  # (M*(T-K+1), C_out)
    dW = (cols.T @ dout2).reshape(W.shape)  # (K, C_in, C_out)
    db = column_sums(dout2)  # (C_out,)
    dcols = (dout2 @ W_flat.T).reshape(M, T_out, K * C_in)  # (M, T-K+1, K*C_in)
    dx = np.zeros((M, T * C_in), dtype=dcols.dtype)  # (M, T*C_in): steps end to end, like a row of cols
    for t in range(T_out):
        dx[:, t * C_in:(t + K) * C_in] += dcols[:, t]
    return dx.reshape(M, T, C_in), dW, db


def mlp_forward(x, layers, dropout_p=0.0, rng=None, active=False):
    """Stack of dense -> ReLU -> dropout blocks: x (..., C_in) -> out (..., C_last).

    `layers` is a list of (W, b); the last block's output width is its W.shape[1]. Dropout is live
    only when `active` (training, or MC-dropout sampling). Any final linear read-out is a separate
    dense_forward call by the caller. The cache is a list with one (dense_cache, relu_cache,
    dropout_cache) triple per layer.
    """
    cache = []
    h = x
    for W, b in layers:
        h, c_dense = dense_forward(h, W, b)  # (..., H)
        h, c_relu = relu_forward(h, inplace=True)  # dense output is fresh and uncached
        h, c_drop = dropout_forward(h, dropout_p, rng, active)
        cache.append((c_dense, c_relu, c_drop))
    return h, cache


def mlp_backward(dout, cache):
    """Gradients of mlp_forward: dout (..., C_last) -> dx (..., C_in), grads [(dW, db), ...] in layer order."""
    grads = []
    for i, (c_dense, c_relu, c_drop) in enumerate(reversed(cache)):
        dout = dropout_backward(dout, c_drop)
        dout = relu_backward(dout, c_relu, inplace=i > 0)  # after the first, dout is ours
        dout, dW, db = dense_backward(dout, c_dense)  # (..., C_in of this layer)
        grads.append((dW, db))
    grads.reverse()
    return dout, grads


# ---- 2. Configuration and parameters -------------------------------------------------------------

EDGE_TYPES = (1, 2, 3)   # goal -> agent, obstacle -> agent, agent -> agent (ep.edge_types)
CONTEXT_EDGE_TYPES = (1, 2)   # the edges from context nodes, which Config.context=False drops
AGGREGATIONS = ("sum", "mean", "attention")
READOUTS = ("change", "kinematic")
GEOMETRY = 5                # numbers per edge that Config.geometry adds (edge_geometry_forward)


class ConfigError(ValueError):
    """A configuration field no model can be built or trained with: which field, what it held and
    what is expected (the command line names the flag that set it)."""

    def __init__(self, field, found, expected):
        super().__init__(f"{field} = {found!r}: expected {expected}")
        self.field, self.expected = field, expected


@dataclasses.dataclass(frozen=True)
class Config:
    """Model sizes and the training curriculum. `CONFIGS` holds the named ones."""
    conv: tuple = (32, 64, 128)       # filters of the Conv1D layers over time (authors)
    kernel: int = 3                   # window W = 1 + len(conv) * (kernel - 1) = 7
    # conv=() is a Markovian model, Kipf's decoder: it sees the last state only (W = 1), and the
    # edge MLPs act on the nodes' normalised states.
    edge: tuple = (128, 128, 128)     # hidden widths of each edge type's MLP (authors: 256, 256, 128)
    node: tuple = (128, 128)          # hidden widths of the node decoder, before the read-out (authors)
    dropout: float = 0.0              # SwarmNet+: inverted dropout after every MLP hidden layer
    # How each agent gathers the messages of each edge type: "sum" (the paper's), "mean" over its
    # incoming edges of that type, which does not grow with the number of neighbours, or
    # "attention", an average weighted by a learned softmax over them (gather_forward).
    aggregation: str = "sum"
    weight_decay: float = 1e-4        # L2 penalty on the MLPs' hidden weights (authors: 1e-3)
    horizons: tuple = (1, 3, 5, 10)   # curriculum: prediction steps of each stage (authors)
    epochs: tuple = (10, 5, 3, 3)     # epochs of each stage (authors)
    batch: tuple = (1024, 512, 256, 256)  # batch size of each stage (authors)
    # Adam's learning rate in each stage: the authors' 1e-3 throughout throws the 10-step stage off
    # (docs/boids_results.md), so the long stages step more gently.
    lr: tuple = (1e-3, 1e-3, 5e-4, 2.5e-4)
    # Not in the paper, each off in a bare Config (docs/ablations.md measures them). "change": the
    # read-out is the change of all four components (the paper's); "kinematic": of the velocity,
    # and the position moves by dt x the new velocity plus a learned correction.
    readout: str = "change"
    input_noise: float = 0.0          # training: N(0, s^2) on the input windows, s in units of delta
    clip_norm: float = 0.0            # training: the gradient's L2 norm clipped to this before Adam (0: off)
    centre: bool = False              # positions about the mean node position of the window's last state
    geometry: bool = False            # each edge's offset times itself and the velocities (edge_geometry_forward)
    # False: the goal's and obstacles' edges are left out of the graph, so the agents must infer
    # them from how they move (Table I's "SwarmNet" without context). Their states stay in the
    # window and are carried as with context, so every metric is computed the same way.
    context: bool = True
    # Fine-tuning: the weight groups that train (weight_group: "conv", "edge", "node", "out"; the
    # authors' transfer to other swarm sizes trained ("node", "out")); the others stay as they
    # are. () trains every weight.
    trainable: tuple = ()

    # What the model computes in one step. A model of another kind (baselines.py's LSTM, NRI) is a
    # subclass of Config with its own ARCH, fields and these methods; rollout, training,
    # checkpoints and evaluation call them and serve it unchanged.
    ARCH: typing.ClassVar[str] = "swarmnet"
    LABEL: typing.ClassVar[str] = "SwarmNet"                      # its row in eval's table

    @property
    def window(self):
        return 1 + len(self.conv) * (self.kernel - 1)

    def layout(self):
        """Every weight: {name: (shape, fan_in)} (param_layout)."""
        return param_layout(self)

    def step_forward(self, window, params, graph, scales, rng=None, active=False):
        """window (B, W, N, 4) -> the agents' next states (B, A, 4), cache (step_forward)."""
        return step_forward(window, params, self, graph, scales, rng, active)

    @staticmethod
    def step_backward(d_prediction, cache):
        """d_prediction (B, A, 4) -> d_window (B, W, N, 4), grads (step_backward)."""
        return step_backward(d_prediction, cache)

    def for_data(self, files):
        """The configuration to train on these episode files: itself (SwarmNet serves any swarm);
        a model of fixed size takes its sizes from them here."""
        return self

    def rollout_begin(self, window, params, graph, scales, rng=None, active=False):
        """What a rollout computes once, from its first window, before the steps: (what runs the
        steps, cache). SwarmNet computes nothing and runs them itself; NRI infers the edges here."""
        return self, None

    def rollout_begin_backward(self, d_window, grads, cache, d_penalty=0.0):
        """The backward of rollout_begin, given the steps' gradients: the first window's and the
        weights' gradients, completed (and the penalty's, weighted by d_penalty)."""
        return d_window, grads

    def penalty(self, cache):
        """A loss term besides the prediction error, from rollout_begin's cache (NRI's KL): none."""
        return 0.0

    def with_curriculum(self, horizons=None, epochs=None, batch=None, lr=None):
        """This configuration with another curriculum: `horizons` (default: its own), one number
        of `epochs` per stage, and `batch` and `lr` for each stage or one for all; a value not
        given keeps its own, or its last stage's when the number of stages changes."""
        stages = len(horizons or self.horizons)
        if epochs and len(epochs) != stages:
            raise ConfigError("epochs", tuple(epochs), f"{stages} numbers, one per stage of the horizons")
        changes = {}
        for name, values in (("horizons", horizons), ("epochs", epochs), ("batch", batch), ("lr", lr)):
            if values is None:
                if len(getattr(self, name)) == stages:
                    continue
                values = getattr(self, name)[-1:]
            if len(values) not in (1, stages):
                raise ConfigError(name, tuple(values), f"one number or {stages}, one per stage")
            changes[name] = tuple(values) * (stages if len(values) == 1 else 1)
        return dataclasses.replace(self, **changes)

    def check(self):
        """Raise ConfigError naming the first field that no model can be built or trained with."""
        check_fields(self, config_rules(self))
        groups = sorted({weight_group(name) for name in self.layout()}) if self.trainable else []
        unknown = [g for g in self.trainable if g not in groups]
        if unknown:
            raise ConfigError("trainable", unknown[0], f"weight groups of this model: {', '.join(groups)}")
        return self


CONFIGS = {
    # Half the authors' weights (263k), narrower where the time goes (the edge MLPs;
    # docs/boids_results.md); the mean over incoming edges, which serves any swarm size where the
    # sum does not (docs/swarm_sizes.md); the kinematic read-out and input noise, which lower the
    # error at every horizon (docs/ablations.md).
    "default": Config(aggregation="mean", readout="kinematic", input_noise=0.3),
    # SwarmNet+: the default with the dropout rate chosen on validation windows (docs/swarmnet_plus.md).
    "plus": Config(aggregation="mean", readout="kinematic", input_noise=0.3, dropout=0.2),
    # The default's mechanisms at a tenth of its weights (24k) and one epoch a stage: --demo is a
    # fixed amount of work of under a minute.
    "demo": Config(conv=(16, 32, 32), edge=(48, 48), node=(48,), aggregation="mean", readout="kinematic",
                   input_noise=0.3, epochs=(1, 1, 1, 1)),
    # The authors' sizes, training numbers and sum (docs/model.md): 559k weights.
    "paper": Config(conv=(32, 64, 128), edge=(256, 256, 128), node=(128, 128), weight_decay=1e-3,
                    lr=(1e-3, 1e-3, 1e-3, 1e-3)),
}


def param_layout(config):
    """Every weight of a configuration: {name: (shape, fan_in)}, in order, nothing allocated (a
    checkpoint is checked against it before any weight is built)."""
    layout = {}

    def layer(name, fan_in, shape):
        layout[name + ".W"], layout[name + ".b"] = (shape, fan_in), ((shape[-1],), fan_in)

    channels = 4
    for i, filters in enumerate(config.conv):
        layer(f"conv{i}", config.kernel * channels, (config.kernel, channels, filters))
        channels = filters
    for t in edge_types(config):
        width = 2 * channels + GEOMETRY * config.geometry     # [h_src, h_dst] (and the edge's geometry)
        for i, hidden in enumerate(config.edge):
            layer(f"edge{t}.{i}", width, (width, hidden))
            width = hidden
        if config.aggregation == "attention":
            layout[f"edge{t}.score"] = ((width,), width)      # scores messages; zero at first: the mean
    width = 4 + config.edge[-1]                               # [last state, summed messages]
    for i, hidden in enumerate(config.node):
        layer(f"node.{i}", width, (width, hidden))
        width = hidden
    layer("out", width, (width, 4))
    return layout


def weight_group(name):
    """The group a weight belongs to, for fine-tuning: its name's first part without the layer
    number ("conv1.W" -> "conv", "edge3.0.W" -> "edge", "node.1.b" -> "node", "out.W" -> "out")."""
    return name.split(".")[0].rstrip("0123456789")


def edge_types(config):
    """The edge types the model sends messages along: all, or only agent -> agent without context."""
    return EDGE_TYPES if config.context else tuple(t for t in EDGE_TYPES if t not in CONTEXT_EDGE_TYPES)


def init_params(config, rng, dtype=np.float32):
    """He-initialised weights for ReLU layers (an edge MLP's rows for the geometry at their own fan-in,
    as if a layer of their own, so that [h_src, h_dst] does not drown them), zero biases, and a
    near-zero read-out (0.01 of He's scale): an untrained model predicts about the last state (the
    copy baseline) and learns the change."""
    params = {}
    for name, (shape, fan_in) in config.layout().items():
        if name.endswith((".b", ".score")):
            params[name] = np.zeros(shape, dtype=dtype)
        else:
            std = (0.01 if name == "out.W" else np.sqrt(2.0)) / np.sqrt(fan_in)
            params[name] = (rng.standard_normal(shape) * std).astype(dtype)
            if config.geometry and name.startswith("edge") and name.endswith(".0.W"):
                params[name][-GEOMETRY:] *= np.sqrt(fan_in / GEOMETRY)
    return params


def mlp_layers(params, prefix, count):
    """The (W, b) pairs of an MLP's `count` layers named prefix.0, prefix.1, ... in params."""
    return [(params[f"{prefix}.{i}.W"], params[f"{prefix}.{i}.b"]) for i in range(count)]


# ---- 3. The graph --------------------------------------------------------------------------------

def _nodes(node_kind):
    """A layout's node indices: (agents, context, obstacles, position), where position[n] is node
    n's place among the agents (-1 for a context node)."""
    agents = np.flatnonzero(node_kind == ep.AGENT)
    position = np.full(len(node_kind), -1)
    position[agents] = np.arange(len(agents))
    return agents, np.flatnonzero(node_kind != ep.AGENT), np.flatnonzero(node_kind == ep.OBSTACLE), position


@dataclasses.dataclass(frozen=True)
class Graph:
    """The edges of one node layout, and the one-hot matrices that move vectors along them.

    Sums over edges are matrix products: `into_agents[t] @ messages` (A, E_t) @ (B, E_t, H) adds
    every message into its destination agent, and `from_nodes[t] @ d_edges` (N, E_t) @ (B, E_t, H)
    adds every edge's gradient back into its source node (the backward of copying node vectors
    onto edges). No Python loop over edges, and the same code serves any graph. `mean_into[t]` is
    `into_agents[t]` with each row divided by its agent's number of incoming edges of type t: the
    mean instead of the sum, which does not grow with the swarm (Config.aggregation).
    """
    node_kind: np.ndarray     # (N,)
    edge_type: np.ndarray     # (N, N), edge_type[src, dst]
    agents: np.ndarray        # (A,) node index of each agent
    context: np.ndarray       # (N - A,) node index of each goal or obstacle
    obstacles: np.ndarray     # node index of each obstacle
    src: dict                 # t -> (E_t,) source node of each edge of type t
    dst: dict                 # t -> (E_t,) destination, as a position in `agents`
    into_agents: dict         # t -> (A, E_t) one-hot
    from_nodes: dict          # t -> (N, E_t) one-hot
    mean_into: dict           # t -> (A, E_t) one-hot / in-degree

    @classmethod
    def build(cls, node_kind, edge_type, dtype=np.float32):
        node_kind, edge_type = np.asarray(node_kind), np.asarray(edge_type)
        agents, context, obstacles, position = _nodes(node_kind)
        src, dst, into_agents, from_nodes, mean_into = {}, {}, {}, {}, {}
        for t in EDGE_TYPES:
            s, d = np.nonzero(edge_type == t)
            src[t], dst[t] = s, position[d]
            into_agents[t] = np.zeros((len(agents), len(s)), dtype=dtype)
            into_agents[t][dst[t], np.arange(len(s))] = 1
            from_nodes[t] = np.zeros((len(node_kind), len(s)), dtype=dtype)
            from_nodes[t][s, np.arange(len(s))] = 1
            degree = np.maximum(into_agents[t].sum(axis=1, keepdims=True), 1)     # (A, 1)
            mean_into[t] = (into_agents[t] / degree).astype(dtype)
        return cls(node_kind, edge_type, agents, context, obstacles, src, dst, into_agents, from_nodes, mean_into)

    def collect(self, aggregation):
        """The (A, E_t) matrices that gather each type's messages into the agents: sum or mean."""
        return self.into_agents if aggregation == "sum" else self.mean_into

    # What the graph step asks of a graph: move vectors along the edges of type t, and back. A
    # BatchGraph answers the same questions for a batch whose windows have different edges.
    def has(self, t):
        return len(self.src[t]) > 0

    def part(self, start, stop):
        """The graph of windows start .. stop - 1 of a batch: every window has these edges."""
        return self

    def from_sources(self, x, t):
        """x (B, N, H) -> (B, E_t, H): each edge's source's vector. np.take rather than [:, index]:
        faster, and its result is C-contiguous (fast to reshape)."""
        return np.take(x, self.src[t], axis=1)

    def from_destinations(self, x_agents, t):
        """x_agents (B, A, H) -> (B, E_t, H): each edge's destination agent's vector."""
        return np.take(x_agents, self.dst[t], axis=1)

    def into_destinations(self, messages, t, aggregation):
        """messages (B, E_t, H) -> (B, A, H): each agent's sum (or mean) of its incoming ones."""
        return self.collect(aggregation)[t] @ messages

    def sources_backward(self, d_edges, t):
        """The backward of from_sources: (B, E_t, H) -> (B, N, H), each edge back to its source."""
        return self.from_nodes[t] @ d_edges

    def destinations_backward(self, d_edges, t):
        """The backward of from_destinations: (B, E_t, H) -> (B, A, H)."""
        return self.into_agents[t] @ d_edges

    def into_destinations_backward(self, d_summed, t, aggregation):
        """The backward of into_destinations: (B, A, H) -> (B, E_t, H)."""
        return self.collect(aggregation)[t].T @ d_summed

    def max_into(self, values, t):
        """values (B, E_t) -> (B, A): the largest value on each agent's incoming edges of type t
        (-inf for an agent without any); the softmax over an agent's edges subtracts it."""
        top = np.full((len(values), len(self.agents)), -np.inf, dtype=values.dtype)
        np.maximum.at(top, (slice(None), self.dst[t]), values)
        return top


# ---- 4. The graph step: forward and backward -----------------------------------------------------

def messages_forward(h, h_agents, layers, graph, t, dropout_p=0.0, rng=None, active=False, geometry=None):
    """Messages along the edges of type t: MLP_t([h_src, h_dst]) for every edge src -> dst ([..., g] given its geometry g).

    h (B, N, C) every node's encoding, h_agents (B, A, C) -> messages (B, E_t, H).
    The first layer acts on a concatenation, and [h_src, h_dst] @ W = h_src @ W[:C] + h_dst @ W[C:],
    so it is applied to the N node vectors first and only then copied onto the E_t edges: N
    products instead of E_t, and E_t grows as N^2.
    """
    (W, b), rest = layers[0], layers[1:]
    C = h.shape[-1]
    from_src, c_src = dense_forward(h, W[:C], b)                   # (B, N, H1), the bias goes here
    from_dst = matmul_last(h_agents, W[C:2 * C])                   # (B, A, H1)
    pre = graph.from_sources(from_src, t) + graph.from_destinations(from_dst, t)   # (B, E_t, H1)
    if geometry is not None:                                       # g's rows of W come last
        pre += matmul_last(geometry, W[2 * C:])
    hidden, c_relu = relu_forward(pre, inplace=True)
    hidden, c_drop = dropout_forward(hidden, dropout_p, rng, active)
    messages, c_mlp = mlp_forward(hidden, rest, dropout_p, rng, active)   # (B, E_t, H)
    return messages, (c_src, h_agents, W[C:], c_relu, c_drop, c_mlp, graph, t, geometry)


def messages_backward(d_messages, cache):
    """d_messages (B, E_t, H) -> dh (B, N, C), dh_agents (B, A, C), [(dW, db), ...] per layer, and
    d_geometry (B, E_t, GEOMETRY) (None without geometry)."""
    c_src, h_agents, W_rest, c_relu, c_drop, c_mlp, graph, t, geometry = cache
    C = h_agents.shape[-1]
    d_hidden, rest_grads = mlp_backward(d_messages, c_mlp)
    # In place once d_hidden is mlp_backward's own array (it is the caller's when `rest` is empty).
    d_pre = relu_backward(dropout_backward(d_hidden, c_drop), c_relu, inplace=bool(rest_grads))  # (B, E_t, H1)
    d_from_src = graph.sources_backward(d_pre, t)                   # (B, N, H1): each edge back to its source
    d_from_dst = graph.destinations_backward(d_pre, t)              # (B, A, H1): ... and to its destination
    dh, dW_src, db = dense_backward(d_from_src, c_src)              # (B, N, C)
    dh_agents = matmul_last(d_from_dst, W_rest[:C].T)               # (B, A, C)
    dW = [dW_src, h_agents.reshape(-1, C).T @ d_from_dst.reshape(-1, W_rest.shape[1])]
    d_geometry = None if geometry is None else matmul_last(d_pre, W_rest[C:].T)   # (B, E_t, GEOMETRY)
    dW += [] if geometry is None else [geometry.reshape(-1, GEOMETRY).T @ d_pre.reshape(-1, d_pre.shape[-1])]
    return dh, dh_agents, [(np.concatenate(dW), db)] + rest_grads, d_geometry


def edge_geometry_forward(last, graph, t, scales):
    """Config.geometry's numbers for each edge src -> dst of type t, from the last states (B, N, 4):
    the offset r = x_src - x_dst times itself, the destination's velocity v and the relative velocity
    u = v_src - v, in units of the std: (r.r, r.v, r x v, r.u, r x u) (B, E_t, GEOMETRY). ReLUs form
    products only piecewise, yet the side an agent turns to round an obstacle is sign(r x v)."""
    std_x, std_v = scales.std[:2].mean(), scales.std[2:].mean()   # one unit per vector: rotations keep the products
    agents = np.take(last, graph.agents, axis=1)                  # (B, A, 4)
    r = (graph.from_sources(last[..., :2], t) - graph.from_destinations(agents[..., :2], t)) / std_x   # (B, E_t, 2)
    v = graph.from_destinations(agents[..., 2:], t) / std_v
    u = graph.from_sources(last[..., 2:], t) / std_v - v
    cross = lambda a, b: a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]   # the lengths times sin(angle)
    products = [(r * r).sum(-1), (r * v).sum(-1), cross(r, v), (r * u).sum(-1), cross(r, u)]
    return np.stack(products, axis=-1), (r, v, u, std_x, std_v, graph, t)   # (B, E_t, 5)


def edge_geometry_backward(d_geometry, cache):
    """d_geometry (B, E_t, GEOMETRY) -> the gradient on the window's last states (B, N, 4)."""
    r, v, u, std_x, std_v, graph, t = cache
    perp = lambda a: np.stack([-a[..., 1], a[..., 0]], axis=-1)   # cross(a, b) = perp(a) . b
    d_rr, d_rv, d_rxv, d_ru, d_rxu = (d_geometry[..., k:k + 1] for k in range(GEOMETRY))
    d_r = 2 * r * d_rr + v * d_rv - perp(v) * d_rxv + u * d_ru - perp(u) * d_rxu   # (B, E_t, 2)
    d_u = r * d_ru + perp(r) * d_rxu
    d_v = r * d_rv + perp(r) * d_rxv - d_u                        # u = v_src - v
    d_last = np.concatenate([graph.sources_backward(d_r, t) / std_x, graph.sources_backward(d_u, t) / std_v], -1)
    d_last[:, graph.agents] += np.concatenate([-graph.destinations_backward(d_r, t) / std_x,
                                               graph.destinations_backward(d_v, t) / std_v], axis=-1)
    return d_last                                                 # (B, N, 4)


def edge_softmax(scores, graph, t):
    """Softmax of the scores (B, E_t) (or (E,) on a BatchGraph) over each agent's incoming edges."""
    top = graph.from_destinations(graph.max_into(scores, t)[..., None], t)[..., 0]   # each edge's agent's max
    exp = np.exp(scores - top)
    total = graph.into_destinations(exp[..., None], t, "sum")      # (B, A, 1)
    return exp / graph.from_destinations(total, t)[..., 0]


def gather_forward(messages, graph, t, aggregation, score=None):
    """Each agent's incoming messages of type t gathered into one vector: (B, E_t, H) -> (B, A, H).

    "sum" and "mean" weigh the edges by 1 and 1 / in-degree. "attention" weighs edge e by
    softmax_e(messages_e . score) over the agent's incoming edges: an average that does not grow
    with the swarm but can single out the neighbour about to collide; at score 0 it is the mean.
    """
    if aggregation != "attention":
        return graph.into_destinations(messages, t, aggregation), (graph, t, aggregation)
    weights = edge_softmax(messages @ score, graph, t)             # (B, E_t)
    gathered = graph.into_destinations(messages * weights[..., None], t, "sum")   # (B, A, H)
    return gathered, (graph, t, aggregation, messages, weights, score)


def gather_backward(d_gathered, cache):
    """d_gathered (B, A, H) -> d_messages (B, E_t, H), d_score (H,) (None unless attention)."""
    graph, t, aggregation = cache[:3]
    if aggregation != "attention":
        return graph.into_destinations_backward(d_gathered, t, aggregation), None
    messages, weights, score = cache[3:]
    d_weighted = graph.into_destinations_backward(d_gathered, t, "sum")   # (B, E_t, H)
    d_weights = (d_weighted * messages).sum(axis=-1)               # (B, E_t)
    # The softmax's backward within each agent's edges: d_score_e = w_e (d_w_e - sum_k w_k d_w_k).
    expected = graph.into_destinations((weights * d_weights)[..., None], t, "sum")  # (B, A, 1)
    d_scores = weights * (d_weights - graph.from_destinations(expected, t)[..., 0])
    d_messages = d_weighted * weights[..., None] + d_scores[..., None] * score
    d_score = d_scores.reshape(-1) @ messages.reshape(-1, messages.shape[-1])
    return d_messages, d_score


@dataclasses.dataclass(frozen=True)
class Scales:
    """Fixed (not learned) units: inputs are (state - mean) / std, the read-out is in units of
    `delta` (the typical one-step change of each component), and losses are divided by `skip`,
    the mean squared one-step change of the agents' states (the paper's "natural skip")."""
    mean: np.ndarray          # (4,)
    std: np.ndarray           # (4,)
    delta: np.ndarray         # (4,)
    skip: float
    dt: float = 0.0           # seconds between states (the kinematic read-out needs it); 0: not recorded


def step_forward(window, params, config, graph, scales, rng=None, active=False):
    """One step of SwarmNet: window (B, W, N, 4) of states -> next agent states (B, A, 4).

    Conv1D over time encodes each node's window; every edge type's MLP sends messages; each agent
    sums its incoming messages and decodes [its last state, the sum] into a change of state.
    """
    B, W, N, D = window.shape
    x = (window - scales.mean) / scales.std                        # (B, W, N, 4)
    if config.centre:                                              # the rules do not depend on where the swarm is
        x[..., :2] -= window[:, -1:, :, :2].mean(axis=2, keepdims=True) / scales.std[:2]
    h = x.transpose(0, 2, 1, 3).reshape(B * N, W, D)               # (B*N, W, 4): time runs along axis 1
    c_conv = []
    for i in range(len(config.conv)):
        h, c = conv_time_forward(h, params[f"conv{i}.W"], params[f"conv{i}.b"])   # (B*N, W', C_i)
        h, c_relu = relu_forward(h, inplace=True)
        c_conv.append((c, c_relu))
    h = h.reshape(B, N, -1)                                        # (B, N, C): W' is 1 now (C = 4 without conv)
    h_agents = np.take(h, graph.agents, axis=1)                    # (B, A, C)
    summed, c_msg, c_gather, c_geometry = 0, {}, {}, {}
    for t in edge_types(config):
        if graph.has(t):
            layers = mlp_layers(params, f"edge{t}", len(config.edge))
            geometry = None
            if config.geometry:
                geometry, c_geometry[t] = edge_geometry_forward(window[:, -1], graph, t, scales)
            messages, c_msg[t] = messages_forward(h, h_agents, layers, graph, t, config.dropout, rng, active, geometry)
            gathered, c_gather[t] = gather_forward(messages, graph, t, config.aggregation,
                                                   params.get(f"edge{t}.score"))
            summed = summed + gathered                             # (B, A, H)
    if isinstance(summed, int):                                    # a graph without edges
        summed = np.zeros((B, len(graph.agents), config.edge[-1]), dtype=x.dtype)
    decoder_in = np.concatenate([x[:, -1, graph.agents], summed], axis=-1)   # (B, A, 4 + H)
    hidden, c_node = mlp_forward(decoder_in, mlp_layers(params, "node", len(config.node)),
                                 config.dropout, rng, active)      # (B, A, H_node)
    change, c_out = dense_forward(hidden, params["out.W"], params["out.b"])  # (B, A, 4), units of delta
    prediction = readout_forward(window[:, -1, graph.agents], change, config, scales)   # (B, A, 4)
    return prediction, (window.shape, c_conv, c_msg, c_node, c_out, config, graph, scales, c_gather, c_geometry)


def readout_forward(last, change, config, scales):
    """The next state from the last (B, A, 4) and the decoder's change (B, A, 4), in units of delta:
    their sum; with the kinematic read-out the position also moves by dt x the new velocity."""
    prediction = last + change * scales.delta
    if config.readout == "kinematic":                              # x_next = x + dt v_next + correction
        prediction[..., :2] += prediction.dtype.type(scales.dt) * prediction[..., 2:]
    return prediction


def readout_backward(d_prediction, config, scales):
    """The backward of readout_forward: the gradient on the next state (B, A, 4) -> on the last
    state (the residual path) and on the change, in delta units: (d_last, d_change)."""
    if config.readout == "kinematic":                              # the new velocity also moved the position
        d_prediction = d_prediction.copy()
        d_prediction[..., 2:] += d_prediction.dtype.type(scales.dt) * d_prediction[..., :2]
    return d_prediction, d_prediction * scales.delta


def step_backward(d_prediction, cache):
    """d_prediction (B, A, 4) -> d_window (B, W, N, 4), grads (dict like params)."""
    (B, W, N, D), c_conv, c_msg, c_node, c_out, config, graph, scales, c_gather, c_geometry = cache
    grads = {}
    d_last, d_change = readout_backward(d_prediction, config, scales)
    d_window = np.zeros((B, W, N, D), dtype=d_prediction.dtype)
    d_window[:, -1, graph.agents] = d_last                         # the residual: last state + change
    d_hidden, grads["out.W"], grads["out.b"] = dense_backward(d_change, c_out)
    d_decoder_in, node_grads = mlp_backward(d_hidden, c_node)      # (B, A, 4 + H)
    for i, (dW, db) in enumerate(node_grads):
        grads[f"node.{i}.W"], grads[f"node.{i}.b"] = dW, db
    dx = np.zeros((B, W, N, D), dtype=d_prediction.dtype)          # gradient w.r.t. the normalised window
    dx[:, -1, graph.agents] = d_decoder_in[..., :D]
    d_summed = d_decoder_in[..., D:]                               # (B, A, H)
    channels = config.conv[-1] if config.conv else D              # without conv, h is the last state
    dh = np.zeros((B, N, channels), dtype=d_prediction.dtype)      # (B, N, C)
    dh_agents = 0                                                  # (B, A, C), added into dh once
    for t, c in c_msg.items():
        d_messages, d_score = gather_backward(d_summed, c_gather[t])   # (B, E_t, H)
        if d_score is not None:
            grads[f"edge{t}.score"] = d_score
        dh_t, dh_agents_t, layer_grads, d_geometry = messages_backward(d_messages, c)
        if d_geometry is not None:
            d_window[:, -1] += edge_geometry_backward(d_geometry, c_geometry[t])
        dh += dh_t
        dh_agents = dh_agents + dh_agents_t
        for i, (dW, db) in enumerate(layer_grads):
            grads[f"edge{t}.{i}.W"], grads[f"edge{t}.{i}.b"] = dW, db
    dh[:, graph.agents] += dh_agents
    dh = dh.reshape(B * N, 1, -1)                                  # (B*N, 1, C)
    for i in reversed(range(len(c_conv))):
        c, c_relu = c_conv[i]
        dh, grads[f"conv{i}.W"], grads[f"conv{i}.b"] = conv_time_backward(relu_backward(dh, c_relu), c)
    dx += dh.reshape(B, N, W, D).transpose(0, 2, 1, 3)             # (B, W, N, 4)
    d_seen = dx / scales.std
    d_window += d_seen
    if config.centre:                                              # every position moved with the last centre
        d_window[:, -1, :, :2] -= d_seen[..., :2].sum(axis=(1, 2))[:, None] / N
    return d_window, grads


# ---- 5. Rollout: predict many steps, backpropagate through all of them ---------------------------

def rollout_forward(window, params, config, graph, scales, steps, context=None, rng=None,
                    active=False, keep=True, input_noise=0.0):
    """Predict `steps` steps by feeding every prediction back in place of the oldest state.

    window (B, W, N, 4); context (B, P, N - A, 4), the goal's and obstacles' states at the predicted
    steps, else they stay where they were -> predictions (B, P, A, 4). keep=False keeps no cache
    (prediction only). input_noise > 0 (SwarmNet+'s sampling): every step sees the window plus
    N(0, input_noise^2), arena units, as the authors' code did; what is fed forward is not noisy.
    """
    stepper, c_begin = config.rollout_begin(window, params, graph, scales, rng, active)
    predictions, caches = [], []
    for s in range(steps):
        seen = window
        if input_noise:
            seen = window + (input_noise * rng.standard_normal(window.shape)).astype(window.dtype)
        prediction, cache = stepper.step_forward(seen, params, graph, scales, rng, active)     # (B, A, 4)
        following = window[:, -1].copy()                           # (B, N, 4)
        if context is not None:
            following[:, graph.context] = context[:, s]
        following[:, graph.agents] = prediction
        window = np.concatenate([window[:, 1:], following[:, None]], axis=1)   # (B, W, N, 4)
        predictions.append(prediction)
        if keep:
            caches.append(cache)
    return np.stack(predictions, axis=1), (caches, context is None, stepper, graph, config, c_begin)


def rollout_penalty(cache):
    """The rollout's loss term besides its error (Config.penalty): 0 for SwarmNet."""
    return cache[4].penalty(cache[5])


def rollout_backward(d_predictions, cache, d_penalty=0.0):
    """d_predictions (B, P, A, 4) -> d_window (B, W, N, 4), grads summed over all steps; with
    d_penalty, also the gradient of d_penalty x rollout_penalty.

    Backpropagation through time: step s's window holds the predictions of the steps before it, so
    the gradient reaching a window's newest slot flows on into the prediction that filled it.
    """
    caches, context_carried, stepper, graph, config, c_begin = cache
    grads = {}
    d_window = None                                                # w.r.t. the window after the last step
    for s in reversed(range(len(caches))):
        d_prediction = d_predictions[:, s]
        d_previous = 0
        if d_window is not None:
            d_prediction = d_prediction + d_window[:, -1, graph.agents]
            d_previous = np.zeros_like(d_window)
            d_previous[:, 1:] = d_window[:, :-1]                   # the window moved one step
            if context_carried:                                    # context copied from the last slot
                d_previous[:, -1, graph.context] += d_window[:, -1, graph.context]
        d_step, step_grads = stepper.step_backward(d_prediction, caches[s])
        d_window = d_previous + d_step
        for name, g in step_grads.items():
            grads[name] = grads[name] + g if name in grads else g
    return config.rollout_begin_backward(d_window, grads, c_begin, d_penalty)


# ---- 6. Loss, penalty and optimizer --------------------------------------------------------------

def mse_forward(predictions, targets, skip):
    """Mean squared error divided by the natural skip: the paper's normalised MSE.

    predictions, targets (B, P, A, 4) -> loss (a float), d_predictions (B, P, A, 4).
    """
    diff = predictions - targets
    loss = float(np.mean(diff.astype(np.float64) ** 2)) / skip
    return loss, diff * diff.dtype.type(2.0 / (diff.size * skip))


def l2_forward(params, coefficient):
    """coefficient * sum of squares of the MLPs' hidden weights (not biases, conv or read-out)."""
    names = [n for n in params if n.endswith(".W") and n.startswith(("edge", "node"))]
    loss = coefficient * sum(float(np.vdot(params[n], params[n])) for n in names)   # no squared copy
    return loss, {n: params[n] * params[n].dtype.type(2 * coefficient) for n in names}


def clip_gradients(grads, max_norm):
    """Scale all gradients down together, in place, so that their joint L2 norm is at most
    max_norm (the direction is kept); returns the norm before. A rare huge gradient of a long
    rollout then moves the weights no further than a typical one."""
    norm = float(np.sqrt(sum(float(np.vdot(g, g)) for g in grads.values())))
    if norm > max_norm:
        for g in grads.values():
            g *= g.dtype.type(max_norm / norm)
    return norm


def adam_update(params, grads, state, lr, beta1=0.9, beta2=0.999, eps=1e-8):
    """One Adam step, in place on `params`; `state` (a dict, empty at first) keeps the moments."""
    state["t"] = state.get("t", 0) + 1
    step_size = lr * np.sqrt(1 - beta2 ** state["t"]) / (1 - beta1 ** state["t"])
    for name, g in grads.items():
        if "m." + name not in state:
            state["m." + name], state["v." + name] = np.zeros_like(g), np.zeros_like(g)
        m, v, p = state["m." + name], state["v." + name], params[name]
        m *= beta1
        m += (1 - beta1) * g
        v *= beta2
        v += (1 - beta2) * g * g
        # p -= step_size * m / (sqrt(v) + eps), written into one scratch array: this runs on every
        # weight at every step, and each temporary of a 128 KiB weight costs fresh pages.
        step = np.sqrt(v)
        step += eps
        np.divide(m, step, out=step)
        step *= step_size
        p -= step
        # The penalty shrinks dead units' weights towards denormals, and every product that reads
        # a denormal runs several times slower (docs/speed.md): flush them to zero.
        p[np.abs(p) < np.finfo(p.dtype).tiny] = 0


# ---- 7. Windows and splits -----------------------------------------------------------------------
# A window is (episode, start): states start..start+W-1 in, start+W..start+W+P-1 as targets. Only
# these index pairs are ever stored; the states of a batch are gathered when it is needed.

def split_episodes(count, seed, fractions=(0.8, 0.1, 0.1)):
    """Shuffle episode indices with `seed` and cut them into train / validation / test."""
    if count < 3:
        raise ValueError(f"{count} episodes: expected at least 3 (train, validation and test need one each)")
    order = np.random.default_rng(seed).permutation(count)
    n_val = max(1, round(count * fractions[1]))
    n_test = max(1, round(count * fractions[2]))
    return {"train": np.sort(order[n_val + n_test:]), "val": np.sort(order[:n_val]),
            "test": np.sort(order[n_val:n_val + n_test])}


def window_index(episodes, steps, window, horizon):
    """Every (episode, start) whose window and `horizon` targets fit in `steps`: (K, 2) int64."""
    starts = np.arange(max(steps - window - horizon + 1, 0))
    pairs = np.broadcast_arrays(np.asarray(episodes)[:, None], starts[None, :])
    return np.stack(pairs, axis=-1).reshape(-1, 2)


def gather(states, index, window, horizon):
    """states (E, T, N, 4), index (B, 2) -> inputs (B, W, N, 4), future (B, P, N, 4)."""
    steps = index[:, 1:] + np.arange(window + horizon)             # (B, W + P)
    chunk = states[index[:, :1], steps]                            # (B, W + P, N, 4)
    return chunk[:, :window], chunk[:, window:]


# ---- 8. Training ---------------------------------------------------------------------------------

class TrainingError(RuntimeError):
    """Training became non-finite; the message says where. The last good checkpoint is kept."""


@dataclasses.dataclass
class Model:
    """What a checkpoint holds: the weights, the sizes they belong to, and the fixed units."""
    params: dict
    config: Config
    scales: Scales
    info: dict = dataclasses.field(default_factory=dict)   # seed, split, data fingerprint, history


@dataclasses.dataclass
class TrainingState:
    """Where a training run is, so that it can go on after a stop to the same result as a run that
    never stopped (`train --resume`). `epoch_rng` is `rng`'s state when the epoch drew its batches,
    so that an epoch cut part-way draws them again; `best` is over completed epochs only.
    """
    params: dict                       # the current weights
    adam: dict                         # Adam's step count "t" and its moments "m.<name>", "v.<name>"
    rng: np.random.Generator           # shuffling and dropout
    best_params: dict
    best: float = np.inf
    stage: int = 1                     # the stage and epoch to run next, from 1
    epoch: int = 1
    batch: int = 0                     # batches of that epoch already done
    epoch_rng: dict = None
    losses: list = dataclasses.field(default_factory=list)   # training losses of those batches
    windows: int = 0                   # ... and their windows
    done: int = 0                      # window-steps trained so far
    elapsed_s: float = 0.0             # training time before this run
    finished: bool = False


def batch_gradients(model, states, graph, index, horizon, rng=None, micro_batch=256):
    """Loss and gradients of the batch of windows `index` (B, 2), rolled out `horizon` steps.

    Worked through `micro_batch` windows at a time, each part weighted by its share: the same
    numbers as in one go, but a part's arrays fit in the processor's cache (docs/speed.md). `rng`
    draws the input noise and the dropout masks; it may be None without them.
    """
    if rng is None and (model.config.input_noise > 0 or model.config.dropout > 0):
        raise ValueError(f"input noise {model.config.input_noise} and dropout {model.config.dropout} draw random "
                         f"numbers: expected an rng (numpy.random.Generator), not None")
    loss, grads = 0.0, {}
    for i in range(0, len(index), micro_batch):
        part, part_graph = index[i:i + micro_batch], graph.part(i, i + micro_batch)
        share = len(part) / len(index)
        window, future = gather(states, part, model.config.window, horizon)
        if model.config.input_noise > 0:                           # what the model sees, not what it must predict
            noise = rng.standard_normal(window.shape).astype(window.dtype)
            window = window + noise * (model.scales.delta * window.dtype.type(model.config.input_noise))
        predictions, cache = rollout_forward(window, model.params, model.config, part_graph, model.scales, horizon,
                                             future[:, :, graph.context], rng, active=model.config.dropout > 0)
        part_loss, d_predictions = mse_forward(predictions, future[:, :, graph.agents], model.scales.skip)
        _, part_grads = rollout_backward(d_predictions * d_predictions.dtype.type(share), cache, share)
        loss += share * (part_loss + rollout_penalty(cache))
        for name, g in part_grads.items():
            grads[name] = grads[name] + g if name in grads else g
    return loss, grads


def _batches(parts, config, horizon, batch, rng):
    """Shuffled batches of training windows: [(file, graph, index (B, 2))], each within one file
    and one swarm shape; a batch whose windows have different edges gets a BatchGraph."""
    batches = []
    for p, part in enumerate(parts):
        for shape in part.shapes:
            index = window_index(np.intersect1d(shape.members, part.split["train"]), part.states.shape[1],
                                 config.window, horizon)
            index = index[rng.permutation(len(index))]
            batches += [(p, graph, rows) for graph, rows in shape_batches([shape], index, batch)]
    order = rng.permutation(len(batches))
    return [batches[i] for i in order]


def _stages(config, epoch_scale, steps):
    """The curriculum as [(horizon, epochs, batch, lr)]: stages whose horizon fits in `steps`."""
    return [(h, max(1, round(n * epoch_scale)), b, lr) for h, n, b, lr in
            zip(config.horizons, config.epochs, config.batch, config.lr) if h <= steps - config.window]


@dataclasses.dataclass
class Part:
    """One training file as the loop uses it: its states (float32), split and swarm shapes."""
    states: np.ndarray                 # (E, T, N, 4)
    split: dict                        # "train", "val", "test" -> episode indices
    shapes: list                       # shape_groups(data)


def train(data, config=CONFIGS["default"], seed=0, out=None, epoch_scale=1.0, max_minutes=None,
          log=print, val_windows=2048, split_seed=0, init=None):
    """Train on an episode dict, or a list of them (e.g. swarms of different sizes, which share
    the scales), with the curriculum of `config`; returns the best Model.

    `split_seed` splits each file into train / validation / test, fixed by default so that
    trainings with other `seed`s are measured on the same test episodes. The normalised MSE on
    validation windows at the last horizon picks the best weights; after every epoch they are
    written to `out` with the state that `resume` goes on from. `epoch_scale` multiplies every
    stage's epochs; after `max_minutes` training stops cleanly with the best model so far. `init`,
    a trained Model, is fine-tuned: its weights and scales are the start, and `config` (its
    architecture) usually trains only some weight groups (`config.trainable`).
    """
    files = _as_files(data)
    config = config.for_data(files).check()
    dts = _check_files(files, config, epoch_scale)
    rng = np.random.default_rng(seed)
    splits = [split_episodes(len(one["states"]), split_seed) for one in files]
    known = [{"data": fingerprint(one), "data_meta": one.get("meta", {}),
              "split": {k: v.tolist() for k, v in split.items()}} for one, split in zip(files, splits)]
    params = init_params(config, rng)
    scales = measure_scales(files, [split["train"] for split in splits])
    info = {"seed": seed, "split_seed": split_seed, **known[0], "epoch_scale": epoch_scale,
            "val_windows": val_windows, "history": []}
    if init is not None:
        params, scales = _fine_tuning_start(init, config, dts), init.scales
        info["fine_tuned_from"] = {key: init.info.get(key) for key in ("data", "data_meta", "seed")}
    if len(files) > 1:
        info["more_files"] = known[1:]
    model = Model({k: v.copy() for k, v in params.items()}, config, scales, info)
    state = TrainingState(params, {}, rng, best_params=model.params)   # the best so far: the start
    for line in _start_lines(model, files, splits):
        log(line)
    return _run_curriculum(files, model, state, out, max_minutes, log)


def training_step(model, state, states, graph, index, horizon, lr, out):
    """One Adam step on the batch `index` of `states`: the loss's gradients, the L2 penalty's,
    only the trainable groups when fine-tuning, a stop on a non-finite value, clipping."""
    config = model.config
    loss, grads = batch_gradients(Model(state.params, config, model.scales), states, graph, index, horizon, state.rng)
    _, penalty_grads = l2_forward(state.params, config.weight_decay)
    for name, g in penalty_grads.items():
        if name in grads:
            grads[name] += g                                       # the backward's own array
        else:
            grads[name] = g                                        # an edge type the graph lacks
    if config.trainable:                                           # fine-tuning: the rest stays as it is
        grads = {name: g for name, g in grads.items() if weight_group(name) in config.trainable}
    bad = [name for name, g in grads.items() if not np.isfinite(g).all()]
    if not np.isfinite(loss) or bad:
        _non_finite(f"loss {loss}" if not np.isfinite(loss) else f"gradient of '{bad[0]}'", state, horizon, lr, out)
    if config.clip_norm > 0:
        clip_gradients(grads, config.clip_norm)
    adam_update(state.params, grads, state.adam, lr)
    state.losses.append(loss)
    state.windows += len(index)
    state.done += len(index) * horizon
    state.batch += 1


def _end_epoch(model, state, score, complete, epochs, stages):
    """Keep the best weights and move the state on to the next epoch (a complete one), or keep
    the cut epoch's place (a budget stopped it part-way). Returns whether the score improved."""
    improved = score < state.best
    if complete:
        if improved:
            state.best, state.best_params = score, {k: v.copy() for k, v in state.params.items()}
        model.params = state.best_params
        state.batch, state.losses, state.windows = 0, [], 0
        state.epoch += 1
        if state.epoch > epochs:
            state.stage, state.epoch = state.stage + 1, 1
        state.finished = state.stage > len(stages)
    else:
        model.params = {k: v.copy() for k, v in state.params.items()} if improved else state.best_params
    return improved


def _run_curriculum(files, model, state, out, max_minutes, log):
    """The training loop of `train` and `resume`: from `state` to the end of the curriculum."""
    started = time.perf_counter()
    config, info = model.config, model.info
    parts = []
    for one, known in zip(files, training_files(info)):
        parts.append(Part(np.asarray(one["states"], dtype=np.float32),
                          {k: np.array(v, dtype=int) for k, v in known["split"].items()}, shape_groups(one)))
    T = min(part.states.shape[1] for part in parts)
    stages = _stages(config, info["epoch_scale"], T)
    val_horizon = min(max(config.horizons), T - config.window)
    val_indices = [np.random.default_rng([info["split_seed"], 1]).permutation(
        window_index(part.split["val"], part.states.shape[1], config.window, val_horizon))[:info["val_windows"]]
        for part in parts]
    planned = sum(n * len(window_index(part.split["train"], part.states.shape[1], config.window, h)) * h
                  for h, n, _, _ in stages for part in parts)
    done_before = state.done
    while state.stage <= len(stages):
        horizon, epochs, batch, lr = stages[state.stage - 1]
        batches = _epoch_batches(parts, config, horizon, batch, state)
        epoch_start, out_of_time = time.perf_counter(), False
        for p, graph, index in batches[state.batch:]:
            training_step(model, state, parts[p].states, graph, index, horizon, lr, out)
            if max_minutes is not None and time.perf_counter() - started > 60 * max_minutes:
                out_of_time = True
                break
        rate = state.windows / max(time.perf_counter() - epoch_start, 1e-9)   # training only (of this run)
        score = _validation_score(Model(state.params, config, model.scales), parts, val_indices, val_horizon)
        if not np.isfinite(score):
            _non_finite(f"validation score {score}", state, horizon, lr, out)
        elapsed = state.elapsed_s + time.perf_counter() - started
        complete = state.batch == len(batches)
        record = {"stage": state.stage, "horizon": horizon, "epoch": state.epoch,
                  "train": float(np.mean(state.losses)), "val": score, "windows_per_s": rate, "elapsed_s": elapsed}
        improved = _end_epoch(model, state, score, complete, epochs, stages)
        info["history"].append(record if complete else {**record, "partial": True})
        if out_of_time:
            info["stopped_early"] = True
        if out:
            saved_elapsed, state.elapsed_s = state.elapsed_s, elapsed
            save_checkpoint(out, model, state)
            state.elapsed_s = saved_elapsed
        left = (elapsed - state.elapsed_s) / max(state.done - done_before, 1) * (planned - state.done)
        windows = sum(len(index) for _, _, index in batches)
        split_by_shapes = len(batches) > 1.1 * -(-windows // batch)   # more batches than the windows need
        log(f"stage {record['stage']}/{len(stages)}  horizon {horizon:2d}  epoch {record['epoch']}/{epochs}"
            f"{' (part)' if not complete else ''}  train {record['train']:.4f}  val({val_horizon}) {score:.4f}"
            f"{' *' if improved else '  '}  {rate:,.0f} windows/s  {clock(elapsed)} elapsed, ~{clock(left)} left"
            + (f"  (batches of {windows / len(batches):.0f} windows on average, not {batch}: "
               f"{sum(len(part.shapes) for part in parts)} swarm shapes, which cannot share a batch)"
               if split_by_shapes else ""))
        if out_of_time:
            log(f"stopping: the budget of {max_minutes} minutes is used up; keeping the best model "
                f"(val {min(score, state.best):.4f})" + (f"; `train --resume` goes on from {out}" if out else ""))
            return model
    return model


# ---- 9. What the loop reads and reports: files, scales, shapes, a batch's graph -----------------

def _validation_score(model, parts, val_indices, horizon):
    """The normalised MSE over every file's validation windows: evaluate_windows per file,
    weighted by how many values each predicted."""
    scores, weights = [], []
    for part, index in zip(parts, val_indices):
        scores.append(evaluate_windows(model, part.states, index, horizon, part.shapes))
        agents = sum(len(shape.graphs[0].agents) * len(shape.members) for shape in part.shapes)
        weights.append(len(index) * horizon * agents / len(part.states))
    if len(scores) == 1:
        return scores[0]
    return float(np.dot(scores, weights) / max(sum(weights), 1e-300))


def _non_finite(what, state, horizon, lr, out):
    kept = f"; the checkpoint of the last good epoch is kept in {out}" if out and state.best < np.inf else ""
    raise TrainingError(f"training became non-finite ({what}) at stage {state.stage} (horizon {horizon}, "
                        f"learning rate {lr}), epoch {state.epoch}, after {state.done:,} window-steps{kept}. "
                        f"Try a smaller learning rate for that stage (--lr).")


def measure_scales(data, episodes, dtype=np.float32):
    """Scales from the (training) episodes given, or lists of them, one per file."""
    if not isinstance(data, (list, tuple)):
        data, episodes = [data], [episodes]
    flats, changes = [], []
    for one, chosen in zip(data, episodes):
        states = one["states"][chosen].astype(np.float64)          # (E', T, N, 4)
        agents = _agent_mask(one)[chosen]                          # (E', N)
        changes.append(np.diff(states, axis=1).transpose(0, 2, 1, 3)[agents].reshape(-1, 4))   # (agent-steps, 4)
        flats.append(states.reshape(-1, 4))
    flat, change = np.concatenate(flats), np.concatenate(changes)
    floor = 1e-6
    return Scales(flat.mean(0).astype(dtype), np.maximum(flat.std(0), floor).astype(dtype),
                  np.maximum(np.sqrt((change ** 2).mean(0)), floor).astype(dtype),
                  float(max((change ** 2).mean(), floor)), float(data[0]["dt"]))


def clock(seconds):
    """Seconds as minutes and seconds, e.g. 4m07s (progress lines, logs)."""
    minutes, seconds = divmod(int(seconds), 60)
    return f"{minutes}m{seconds:02d}s"


def _as_files(data):
    """One episode dict, or a list of them (files of different swarm sizes): always a list."""
    return list(data) if isinstance(data, (list, tuple)) else [data]


def _check_files(files, config, epoch_scale):
    """Raise ValueError if the files' episodes cannot train `config`; else their dts, sorted."""
    T = min(one["states"].shape[1] for one in files)
    if T < config.window + 1:
        raise ValueError(f"episodes of {T} steps: expected at least {config.window + 1} "
                         f"(a window of {config.window} and one step to predict)")
    if not _stages(config, epoch_scale, T):
        raise ValueError(f"horizons {' '.join(map(str, config.horizons))}: none fits in episodes of {T} steps "
                         f"(a window of {config.window} and the horizon); expected at most {T - config.window}")
    dts = sorted({float(one["dt"]) for one in files})
    if config.readout == "kinematic" and len(dts) > 1:
        raise ValueError(f"readout 'kinematic' moves positions by dt x velocity: expected files of one dt, "
                         f"not {', '.join(map(str, dts))} (or train with --readout change)")
    return dts


def _start_lines(model, files, splits):
    """What a training says first: a note on the stages that do not fit the episodes, if any, and
    the weights, episodes, stages and seeds."""
    config, info = model.config, model.info
    T = min(one["states"].shape[1] for one in files)
    dropped = [h for h in config.horizons if h > T - config.window]
    note = [f"note: episodes of {T} steps fit horizons up to {T - config.window}; the stages at horizon "
            f"{', '.join(map(str, dropped))} are left out"] if dropped else []
    count = lambda key: sum(len(split[key]) for split in splits)
    counts = ", ".join(f"{n} agents" for n in _agent_counts(files))
    sizes = f" in {len(files)} files ({counts})" if len(files) > 1 else ""
    return note + [f"training {sum(p.size for p in model.params.values()):,} weights on {count('train')} "
                   f"episodes{sizes} ({count('val')} validation, {count('test')} test held out), "
                   f"{len(_stages(config, info['epoch_scale'], T))} stages, seed {info['seed']}, "
                   f"split seed {info['split_seed']}"]


def _agent_counts(files):
    """The number of agents in each file's first episode."""
    first_kinds = [np.asarray(one["node_kind"]).reshape(-1, one["states"].shape[2])[0] for one in files]
    return [int((kinds == ep.AGENT).sum()) for kinds in first_kinds]


def graph_groups(data):
    """Episodes grouped by node layout (node kinds and edges): [(Graph, episode indices)]."""
    E, _, N, _ = data["states"].shape
    kinds = node_kinds(data)
    edges = np.broadcast_to(data["edge_type"], (E, N, N)).reshape(E, N * N)
    layouts, which = np.unique(np.concatenate([kinds, edges], axis=1), axis=0, return_inverse=True)
    return [(Graph.build(layout[:N], layout[N:].reshape(N, N)), np.flatnonzero(which.ravel() == g))
            for g, layout in enumerate(layouts)]


@dataclasses.dataclass(frozen=True)
class Shape:
    """The episodes of one swarm shape (the same nodes and node kinds), whatever their edges:
    windows of these episodes can share a batch."""
    graphs: list              # one Graph per edge layout among them
    edges: np.ndarray         # (L, N, N) the edge types of each layout
    members: np.ndarray       # episode indices
    layout: np.ndarray        # (E,) each episode's place in `graphs`, -1 if not of this shape

    def graph(self, rows):
        """The graph of a batch of windows `rows` (B, 2) of these episodes: their layout's Graph
        when they share one, else a BatchGraph of each window's edges."""
        which = self.layout[rows[:, 0]]
        if (which == which[0]).all():
            return self.graphs[which[0]]
        return BatchGraph.from_edge_types(self.graphs[0].node_kind, self.edges[which])


def shape_groups(data):
    """A file's episodes by swarm shape: [Shape], the graph_groups() of one shape in each."""
    shapes = {}
    for graph, members in graph_groups(data):
        shapes.setdefault(graph.node_kind.tobytes(), []).append((graph, members))
    result = []
    for layouts in shapes.values():
        layout = np.full(len(data["states"]), -1)
        for i, (_, members) in enumerate(layouts):
            layout[members] = i
        result.append(Shape([g for g, _ in layouts], np.stack([g.edge_type for g, _ in layouts]),
                            np.sort(np.concatenate([m for _, m in layouts])), layout))
    return result


def shape_batches(shapes, index, batch):
    """The windows `index` (K, 2) in batches of at most `batch`, each within one swarm shape and
    in the order of `index`: yields (graph, rows)."""
    for shape in shapes:
        rows = index[np.isin(index[:, 0], shape.members)]
        for i in range(0, len(rows), batch):
            yield shape.graph(rows[i:i + batch]), rows[i:i + batch]


def node_kinds(data):
    """Every episode's node kinds, (E, N), whichever of the two forms the file gave."""
    E, _, N, _ = data["states"].shape
    return np.broadcast_to(data["node_kind"], (E, N))


def _agent_mask(data):
    return node_kinds(data) == ep.AGENT


@dataclasses.dataclass(frozen=True)
class BatchGraph:
    """The edges of a batch whose windows share their nodes but not their edges (the chaser's
    chase graphs, who sees whom among robots): every edge in one flat list, from node flat_src[t][e]
    of the batch's B*N nodes to agent flat_dst[t][e] of its B*A agents, window by window, with
    sparse matrices that sum along them. It answers the graph step's questions as Graph does.
    """
    node_kind: np.ndarray     # (N,)
    edge_type: np.ndarray     # (B, N, N), each window's edge_type[src, dst]
    agents: np.ndarray
    context: np.ndarray
    obstacles: np.ndarray
    flat_src: dict            # t -> (E,)
    flat_dst: dict            # t -> (E,)
    into_agents: dict         # t -> (B*A, E) sparse one-hot
    mean_into: dict           # t -> (B*A, E) sparse, one-hot / in-degree
    from_nodes: dict          # t -> (B*N, E) sparse one-hot

    @classmethod
    def from_edge_types(cls, node_kind, edge_type, dtype=np.float32):
        """The batch graph of windows that share node_kind (N,) but each have their own edges,
        edge_type (B, N, N)."""
        from scipy import sparse
        node_kind, edge_type = np.asarray(node_kind), np.asarray(edge_type)
        (B, N, _), (agents, context, obstacles, position) = edge_type.shape, _nodes(node_kind)
        A = len(agents)
        flat_src, flat_dst, into_agents, mean_into, from_nodes = {}, {}, {}, {}, {}
        for t in EDGE_TYPES:
            window, src, dst = np.nonzero(edge_type == t)                                  # (E,) each
            flat_src[t], flat_dst[t] = window * N + src, window * A + position[dst]
            edges, ones = np.arange(len(src)), np.ones(len(src), dtype=dtype)
            into_agents[t] = sparse.csr_matrix((ones, (flat_dst[t], edges)), shape=(B * A, len(edges)))
            degree = np.maximum(np.bincount(flat_dst[t], minlength=B * A), 1)
            mean_into[t] = sparse.csr_matrix(((1 / degree[flat_dst[t]]).astype(dtype), (flat_dst[t], edges)),
                                             shape=(B * A, len(edges)))
            from_nodes[t] = sparse.csr_matrix((ones, (flat_src[t], edges)), shape=(B * N, len(edges)))
        return cls(node_kind, edge_type, agents, context, obstacles, flat_src, flat_dst, into_agents, mean_into,
                   from_nodes)

    @property
    def windows(self):
        return len(self.edge_type)

    def has(self, t):
        return len(self.flat_src[t]) > 0

    def part(self, start, stop):
        """The batch graph of windows start .. stop - 1 alone (a micro-batch of this batch)."""
        return BatchGraph.from_edge_types(self.node_kind, self.edge_type[start:stop],
                                          self.into_agents[EDGE_TYPES[0]].dtype)

    def from_sources(self, x, t):                                  # (B, N, H) -> (E, H)
        return np.take(x.reshape(-1, x.shape[-1]), self.flat_src[t], axis=0)

    def from_destinations(self, x_agents, t):                      # (B, A, H) -> (E, H)
        return np.take(x_agents.reshape(-1, x_agents.shape[-1]), self.flat_dst[t], axis=0)

    def _collect(self, t, aggregation):
        return self.into_agents[t] if aggregation == "sum" else self.mean_into[t]

    def into_destinations(self, messages, t, aggregation):         # (E, H) -> (B, A, H)
        return np.asarray(self._collect(t, aggregation) @ messages).reshape(self.windows, len(self.agents), -1)

    def sources_backward(self, d_edges, t):                        # (E, H) -> (B, N, H)
        return np.asarray(self.from_nodes[t] @ d_edges).reshape(self.windows, -1, d_edges.shape[-1])

    def destinations_backward(self, d_edges, t):                   # (E, H) -> (B, A, H)
        return np.asarray(self.into_agents[t] @ d_edges).reshape(self.windows, len(self.agents), -1)

    def into_destinations_backward(self, d_summed, t, aggregation):   # (B, A, H) -> (E, H)
        return np.asarray(self._collect(t, aggregation).T @ d_summed.reshape(-1, d_summed.shape[-1]))

    def max_into(self, values, t):                                 # (E,) -> (B, A)
        top = np.full(self.windows * len(self.agents), -np.inf, dtype=values.dtype)
        np.maximum.at(top, self.flat_dst[t], values)
        return top.reshape(self.windows, len(self.agents))


def evaluate_windows(model, states, index, horizon, shapes, batch=512):
    """Normalised MSE of the model's `horizon`-step rollouts on the windows `index` (K, 2) of
    episodes of these shapes (shape_groups)."""
    total, count = 0.0, 0
    for graph, rows in shape_batches(shapes, index, batch):
        window, future = gather(states, rows, model.config.window, horizon)
        predictions, _ = rollout_forward(window, model.params, model.config, graph, model.scales,
                                         horizon, future[:, :, graph.context], keep=False)
        total += float(np.sum((predictions - future[:, :, graph.agents]).astype(np.float64) ** 2))
        count += predictions.size
    return total / max(count, 1) / model.scales.skip


# ---- 10. Resuming, fine-tuning and checkpoint files ----------------------------------------------

def resume(path, data, max_minutes=None, log=print, kinds=None):
    """Go on with the training whose checkpoint is `path`, on the file(s) it was trained on, in the
    same order, to the same weights as a run that never stopped; `max_minutes` is this run's budget."""
    model, state = load_training_state(path, kinds)
    files, known = _as_files(data), training_files(model.info)
    if len(files) != len(known) or any(trained_on(model, one) != i for i, one in enumerate(files)):
        raise ValueError(f"'{path}' was trained on another data set: {len(known)} file(s) with fingerprints "
                         f"{', '.join(k.get('data', '?') for k in known)}; these are "
                         f"{', '.join(fingerprint(one) for one in files)}: resume on the same files, in the same order")
    if state.finished:
        raise ValueError(f"'{path}': nothing to resume, its training finished all its stages")
    # A partial epoch's record (a budget stopped it) is replaced by the whole epoch's.
    model.info["history"] = [r for r in model.info["history"] if not r.get("partial")]
    model.info.pop("stopped_early", None)
    log(f"resuming '{path}' at stage {state.stage}, epoch {state.epoch}"
        + (f", batch {state.batch + 1}" if state.batch else "")
        + f" ({state.done:,} window-steps done, best validation score {state.best:.4f})")
    return _run_curriculum(files, model, state, path, max_minutes, log)


def _epoch_batches(parts, config, horizon, batch, state):
    """This epoch's shuffled batches; an epoch a stop cut part-way gets the same batches again
    (the generator's state at the epoch's start is kept), so that resuming continues it exactly."""
    if state.batch == 0:
        state.epoch_rng = state.rng.bit_generator.state
        return _batches(parts, config, horizon, batch, state.rng)
    now, state.rng.bit_generator.state = state.rng.bit_generator.state, state.epoch_rng
    batches = _batches(parts, config, horizon, batch, state.rng)
    state.rng.bit_generator.state = now
    return batches


def _fine_tuning_start(init, config, dts):
    """The weights a fine-tuning starts from: a copy of `init`'s, which must fit `config`."""
    if type(init.config) is not type(config):
        raise ValueError(f"--init holds a '{init.config.ARCH}' model; this training is of a '{config.ARCH}' model")
    expected = {name: shape for name, (shape, _) in config.layout().items()}
    found = {name: value.shape for name, value in init.params.items()}
    for name in sorted(set(expected) | set(found)):
        if expected.get(name) != found.get(name):
            raise ValueError(f"--init: its weight '{name}' is {found.get(name, 'missing')}, this configuration's "
                             f"{expected.get(name, 'missing')}; fine-tuning keeps the model's architecture (its "
                             f"widths, edge types and gathering)")
    if config.readout == "kinematic" and not np.isclose(dts[0], init.scales.dt):
        raise ValueError(f"--init moves positions by dt x velocity with dt {init.scales.dt}; these files have dt "
                         f"{dts[0]}")
    return {name: value.astype(np.float32, copy=True) for name, value in init.params.items()}


class CheckpointError(ValueError):
    """A checkpoint file is missing, damaged or not a SwarmNet checkpoint; the message says which."""


def fingerprint(data):
    """A short hash of everything the model reads from a data set (states, node kinds, edges, dt):
    tells whether eval, predict or resume is looking at the training file."""
    digest = hashlib.sha256()
    for key in ("states", "node_kind", "edge_type", "dt"):
        value = np.ascontiguousarray(data[key])
        digest.update(f"{key} {value.dtype.str} {value.shape};".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()[:16]


def training_files(info):
    """What a checkpoint knows of each file it was trained on: [{"data" (fingerprint), "data_meta",
    "split"}]. The first file's are at the top of `info` (info["split"] is its split), the others'
    in info["more_files"]."""
    first = {key: info[key] for key in ("data", "data_meta", "split") if key in info}
    return [first] + list(info.get("more_files", []))


def trained_on(model, data):
    """The index of `data` among the files the model was trained on, or None."""
    mine = fingerprint(data)
    return next((i for i, known in enumerate(training_files(model.info)) if known.get("data") == mine), None)


CHECKPOINT_FORMAT = "swarmnet-checkpoint-2"


def save_checkpoint(path, model, state=None):
    """Write a model to `path` (.npz) atomically: a crash leaves the old file or none, never half.

    With a TrainingState the file also holds what `resume` needs: the current weights, Adam's
    moments and the generator's state ("resume/..." keys; about four times the model's size).
    """
    arrays = {f"param/{name}": value for name, value in model.params.items()}
    arrays.update({"scales/mean": model.scales.mean, "scales/std": model.scales.std,
                   "scales/delta": model.scales.delta, "scales/skip": np.float64(model.scales.skip),
                   "scales/dt": np.float64(model.scales.dt),
                   "config": np.array(json.dumps(dataclasses.asdict(model.config))),
                   "arch": np.array(model.config.ARCH),
                   "info": np.array(json.dumps(model.info)), "format": np.array(CHECKPOINT_FORMAT)})
    if state is not None:
        arrays.update({f"resume/param/{name}": value for name, value in state.params.items()})
        arrays.update({f"resume/adam/{name}": value for name, value in state.adam.items() if name != "t"})
        if state.best_params is not model.params:                  # only after a budget's partial epoch
            arrays.update({f"resume/best/{name}": value for name, value in state.best_params.items()})
        progress = {name: getattr(state, name) for name in ("best", "stage", "epoch", "batch", "epoch_rng",
                                                            "losses", "windows", "done", "elapsed_s", "finished")}
        progress.update(adam_t=state.adam.get("t", 0), rng=state.rng.bit_generator.state)
        arrays["resume"] = np.array(json.dumps(progress))
    ep.write_npz(path, arrays)


def _read_checkpoint(path, kinds=None):
    """A checkpoint's arrays, its Model, and the expected shape of every weight. `kinds` maps each
    model kind's ARCH to its Config class (baselines.py passes its own); default: SwarmNet only."""
    kinds = {Config.ARCH: Config} if kinds is None else kinds
    arrays = ep.read_npz(path, CheckpointError, "a SwarmNet checkpoint")
    found = str(arrays.get("format", ""))
    if not found.startswith("swarmnet-checkpoint"):
        raise CheckpointError(f"'{path}': not a SwarmNet checkpoint (no 'format' key saying "
                              f"{CHECKPOINT_FORMAT}; keys: {sorted(arrays)[:6]})")
    if found != CHECKPOINT_FORMAT:
        raise CheckpointError(f"'{path}': a checkpoint of format '{found}'; expected {CHECKPOINT_FORMAT}: train "
                              f"the model again with this version")
    if "arch" not in arrays:
        raise CheckpointError(f"'{path}': 'arch' is missing; expected the model's kind ({', '.join(kinds)})")
    arch = str(arrays["arch"])
    if arch not in kinds:
        raise CheckpointError(f"'{path}': a model of kind '{arch}', which this program does not know "
                              f"(it knows {', '.join(kinds)}); baselines.py reads the baselines' checkpoints")
    try:
        fields = json.loads(str(arrays["config"]))
        config = kinds[arch](**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})
        info = json.loads(str(arrays["info"]))
        if not isinstance(info, dict):
            raise TypeError(f"'info' is {type(info).__name__}, not a JSON object")
    except (KeyError, TypeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"'{path}': damaged configuration ({type(err).__name__}: {err})") from None
    try:
        config.check()
    except ValueError as err:
        raise CheckpointError(f"'{path}': its 'config' cannot be a model's: {err}") from None
    scales = _read_scales(path, arrays)
    expected = {name: shape for name, (shape, _) in config.layout().items()}
    return arrays, Model(_weights(path, arrays, "param/", expected), config, scales, info), expected


def _read_scales(path, arrays):
    """The checkpoint's fixed units, each checked like a weight, and all but the mean > 0: states
    are divided by std, the read-out is in units of delta, losses by skip; dt is the data's."""
    values = _weights(path, arrays, "scales/", {"mean": (4,), "std": (4,), "delta": (4,), "skip": (), "dt": ()})
    for name in ("std", "delta", "skip", "dt"):
        if not (values[name] > 0).all():
            raise CheckpointError(f"'{path}': 'scales/{name}' is {values[name]!r}; expected values > 0")
    return Scales(values["mean"], values["std"], values["delta"], float(values["skip"]), float(values["dt"]))


def _weights(path, arrays, prefix, expected):
    """The weights stored under `prefix`, each checked for presence, shape, dtype and values."""
    params = {}
    for name, shape in expected.items():
        value = arrays.get(prefix + name)
        label = f"weight '{name}'" if prefix == "param/" else f"'{prefix}{name}'"
        if value is None:
            raise CheckpointError(f"'{path}': {label} is missing")
        if value.shape != shape or not np.issubdtype(value.dtype, np.floating):
            raise CheckpointError(f"'{path}': {label} has shape {value.shape} and dtype {value.dtype}; expected "
                                  f"{shape}, floating point" + (", for this configuration" if "param/" in prefix else ""))
        if not np.isfinite(value).all():
            raise CheckpointError(f"'{path}': {label} holds non-finite values")
        params[name] = value
    return params


def load_checkpoint(path, kinds=None):
    """Read a checkpoint and check it fully: keys, the configuration, every weight's shape and values."""
    return _read_checkpoint(path, kinds)[1]


def load_training_state(path, kinds=None):
    """A checkpoint's Model and the TrainingState to go on from, both checked like the weights."""
    arrays, model, expected = _read_checkpoint(path, kinds)
    if "resume" not in arrays:
        raise CheckpointError(f"'{path}': holds a model but no training state to resume from "
                              f"(written by a version before `train --resume`)")
    try:
        progress = json.loads(str(arrays["resume"]))
        rng = np.random.default_rng()
        rng.bit_generator.state = progress.pop("rng")
        adam_t = progress.pop("adam_t")
        state = TrainingState(_weights(path, arrays, "resume/param/", expected), {"t": adam_t}, rng, None, **progress)
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as err:
        raise CheckpointError(f"'{path}': damaged training state ({type(err).__name__}: {err})") from None
    # Adam keeps moments only for the weights that had gradients (not an edge type's biases when
    # no graph has that type), so the moments are checked for the names that are there.
    stored = {name: shape for name, shape in expected.items() if f"resume/adam/m.{name}" in arrays}
    for moment in ("m", "v"):
        state.adam.update({f"{moment}.{name}": value for name, value in
                           _weights(path, arrays, f"resume/adam/{moment}.", stored).items()})
    has_own_best = any(key.startswith("resume/best/") for key in arrays)
    state.best_params = _weights(path, arrays, "resume/best/", expected) if has_own_best else model.params
    return model, state


# ---- 11. Checking configuration values -----------------------------------------------------------

def config_rules(config):
    """Config.check's rules: (field, test, what is expected) for check_fields."""
    stages = len(config.horizons) if isinstance(config.horizons, tuple) else 0
    one_per_stage = lambda v: isinstance(v, tuple) and len(v) == stages > 0
    rules = [("conv", lambda v: widths(v, 0), "zero or more layer widths >= 1"),
             ("edge", lambda v: widths(v, 1), "one or more layer widths >= 1"),
             ("node", lambda v: widths(v, 1), "one or more layer widths >= 1"),
             *[(name, lambda v: isinstance(v, (bool, np.bool_)), "True or False")
               for name in ("context", "centre", "geometry")],
             ("aggregation", lambda v: v in AGGREGATIONS, f"one of {', '.join(AGGREGATIONS)}"),
             ("kernel", lambda v: whole(v) and v >= 1, "a whole number >= 1"),
             ("dropout", lambda v: number(v) and 0 <= v < 1, "a probability in [0, 1)")]
    rules += [(name, lambda v: number(v) and v >= 0, "a number >= 0")
              for name in ("weight_decay", "input_noise", "clip_norm")]
    rules += [("readout", lambda v: v in READOUTS, f"one of {', '.join(READOUTS)}"),
              ("trainable", lambda v: isinstance(v, tuple) and all(isinstance(g, str) for g in v),
               "a tuple of weight groups' names")]
    for name in ("horizons", "epochs", "batch", "lr"):
        good = (lambda v: number(v) and v > 0) if name == "lr" else (lambda v: whole(v) and v >= 1)
        rules += [(name, one_per_stage, "one value per curriculum stage, as many as horizons"),
                  (name, lambda v, good=good: all(good(x) for x in v),
                   "numbers > 0" if name == "lr" else "whole numbers >= 1")]
    return rules


def check_fields(config, rules):
    """Raise ConfigError for the first field of `config` that breaks its rule, in the order of
    `rules`, [(field, holds (a predicate on its value), expected)]; else return config."""
    for field, holds, expected in rules:
        if not holds(getattr(config, field)):
            raise ConfigError(field, getattr(config, field), expected)
    return config


def whole(value):
    """Whether a configuration value is a whole number (and not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def number(value):
    """Whether a configuration value is a finite number (and not a bool)."""
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and bool(np.isfinite(value))


def widths(value, least):
    """Whether a configuration value is a tuple of at least `least` layer widths, each >= 1."""
    return isinstance(value, tuple) and len(value) >= least and all(whole(w) and w >= 1 for w in value)


if __name__ == "__main__":
    import sys
    import cli                        # the command line: it imports this module and the others
    sys.exit(cli.main())
