"""swarmnet.py: SwarmNet (Zhou et al., 2019) in NumPy, every backward pass written by hand.

    python swarmnet.py --demo [--seed S] [--max-minutes M]      # data, training, table, picture (under a minute)
    python swarmnet.py train --data boids.npz [more.npz ...] --out model.npz [--config default|paper]
                             [--seed S] [--split-seed S] [--epoch-scale F] [--max-minutes M]
    python swarmnet.py train --data boids.npz --out model.npz --resume   # go on after a stop
    python swarmnet.py eval --model model.npz [more.npz ...] --data boids.npz --steps 5 40 [--json] [--breakdown]
    python swarmnet.py eval --model model.npz --sizes 3 5 10 20 40      # error against swarm size
    python swarmnet.py predict --model model.npz --data boids.npz --episode 3 --out rollout.png
    python swarmnet.py train --data big.npz --out tuned.npz --init model.npz --trainable node out   # fine-tune
    python swarmnet.py sample --model plus.npz --data boids.npz --episode 3 --samples 100 --out futures.png
    python swarmnet.py bench

Read it top to bottom: layers (each forward beside its backward) -> the graph (one layout, or a
batch of layouts) -> the graph step -> rollout and backpropagation through time -> loss and Adam
-> windows -> training, checkpoints and resuming -> evaluation and pictures -> SwarmNet+'s sampled
futures -> speed -> command line.

The network (paper Fig. 3): a Conv1D encoder over each node's window of W = 7 states, one message
MLP per edge type (goal -> agent, obstacle -> agent, agent -> agent) on [h_src, h_dst], a sum of
the messages into each agent, and a decoder from [last state, summed messages] to a change of
state, added to the last state. Predictions are fed back in to roll out many steps; training
backpropagates through the whole rollout with a curriculum of growing horizons.

Left out, and why: no autograd (the point is to see every gradient); no GPU and no float16 (NumPy
on a laptop CPU, float32 for training, float64 for gradient checks); no batch norm (the authors
switched it off); the Kipf and LSTM rivals are in baselines.py (this file's own table compares
against copy-last-state and constant velocity, which need no training and cannot be mis-tuned).
Our additions to the paper, each explained where it is made: fixed input and output scales,
Adam's learning rate lowered on the long-horizon stages (with the authors' constant 1e-3 the
10-step stage's loss jumps, 4.33 against 1.65 in its first epoch: docs/boids_results.md), the edge
MLP's first layer applied to nodes before edges, a mean or a learned attention over incoming
edges beside the paper's sum (Config.aggregation), batches whose windows have different edges
(BatchGraph), a kinematic read-out (positions move by dt x the predicted velocity) and input
noise in training, both on in the default configuration, and gradient clipping, off unless asked
for (Config.readout, input_noise, clip_norm).
Every table gives the normalised MSE in two conventions, ours and the authors' (whose code made
the paper's Table I); `evaluate` says how each is computed.
For the rivals and ablations (baselines.py, which this file never imports): `Config.conv = ()`
is Kipf's Markovian decoder, `Config.context = False` drops the goal's and obstacles' edges, and
a model of another kind is a Config subclass with its own `layout`, `step_forward` and
`step_backward` (and `rollout_begin`, where NRI infers its edges), which rollout, training,
checkpoints and evaluation call.
"""
import argparse
import ctypes
import dataclasses
import hashlib
import json
import os
import sys
import time
import typing

import numpy as np

import episodes as ep
import paper
import sims


# Shape legend: B batch, W window (time steps in), P predicted steps, N nodes, A agents,
# E edges, D state (4: x, y, vx, vy), C channels, H hidden, K kernel, M any number of rows.

# ---- 1. Layers: each forward beside its backward -----------------------------------------------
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


# ---- Gradient checking (used by tests and notebooks) -------------------------------------------


def numerical_gradient(f, x, eps=1e-6):
    """Central-difference gradient of the scalar f() with respect to the array x (same shape as x).

    f takes no arguments and must read x, which is perturbed in place one element at a time and
    restored exactly (the saved value is written back, not x + eps - eps). x must be float64:
    in float32 a step of 1e-6 is lost in rounding and the differences are noise.
    """
    if x.dtype != np.float64:
        raise TypeError(f"numerical_gradient needs a float64 array, got {x.dtype}")
    grad = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        saved = x[i]
        x[i] = saved + eps
        f_plus = float(f())
        x[i] = saved - eps
        f_minus = float(f())
        x[i] = saved
        grad[i] = (f_plus - f_minus) / (2 * eps)
    return grad


def relative_error(analytic, numeric):
    """One scale-free number per array: ||a - n|| / (||a|| + ||n||), 0 for a match, at most 1.

    Norm-wise rather than element-wise, so tiny gradient entries (pure rounding noise) cannot
    blow it up; the 1e-300 floor only avoids 0/0 when both are exactly zero.
    """
    a = np.asarray(analytic, dtype=np.float64)
    n = np.asarray(numeric, dtype=np.float64)
    return float(np.linalg.norm(a - n) / max(np.linalg.norm(a) + np.linalg.norm(n), 1e-300))


# ---- 2. Configuration and parameters ----------------------------------------------------------

EDGE_TYPES = (1, 2, 3)   # goal -> agent, obstacle -> agent, agent -> agent (ep.edge_types)
CONTEXT_EDGE_TYPES = (1, 2)   # the edges from context nodes, which Config.context=False drops
AGGREGATIONS = ("sum", "mean", "attention")
READOUTS = ("change", "kinematic")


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
    # Adam's learning rate in each stage. The authors kept 1e-3 throughout; here that throws the
    # 10-step stage off (its first epoch's loss is 4.3 instead of 1.6, and the validation score
    # rises) and leaves 40-step rollouts worse (18.19 against 16.58; docs/boids_results.md), so
    # the long stages step more gently.
    lr: tuple = (1e-3, 1e-3, 5e-4, 2.5e-4)
    # Not in the paper, each off in a bare Config, which is the paper's model; CONFIGS["default"]
    # turns on the first two (docs/ablations.md measures them):
    # "change": the read-out is the change of all four components (the paper's); "kinematic": it is
    # the change of velocity, and the position moves by dt x the new velocity plus a learned
    # correction (the simulators' semi-implicit Euler step, x += v dt, built in).
    readout: str = "change"
    input_noise: float = 0.0          # training: N(0, s^2) on the input windows, s in units of delta
    clip_norm: float = 0.0            # training: the gradient's L2 norm clipped to this before Adam (0: off)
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

    def check(self):
        """Raise ValueError naming the first field that no model can be built or trained with."""
        whole = lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool)
        number = lambda v: isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and np.isfinite(v)
        for name in ("conv", "edge", "node"):
            widths = getattr(self, name)
            empty_ok = name == "conv"                              # no Conv1D: the last state only
            if (not isinstance(widths, tuple) or not (widths or empty_ok)
                    or not all(whole(w) and w >= 1 for w in widths)):
                expected = "zero or more" if empty_ok else "one or more"
                raise ConfigError(name, widths, f"{expected} layer widths >= 1")
        if not isinstance(self.context, (bool, np.bool_)):
            raise ConfigError("context", self.context, "True or False")
        if self.aggregation not in AGGREGATIONS:
            raise ConfigError("aggregation", self.aggregation, f"one of {', '.join(AGGREGATIONS)}")
        if not (whole(self.kernel) and self.kernel >= 1):
            raise ConfigError("kernel", self.kernel, "a whole number >= 1")
        if not (number(self.dropout) and 0 <= self.dropout < 1):
            raise ConfigError("dropout", self.dropout, "a probability in [0, 1)")
        for name in ("weight_decay", "input_noise", "clip_norm"):
            if not (number(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(name, getattr(self, name), "a number >= 0")
        if self.readout not in READOUTS:
            raise ConfigError("readout", self.readout, f"one of {', '.join(READOUTS)}")
        if not (isinstance(self.trainable, tuple) and all(isinstance(g, str) for g in self.trainable)):
            raise ConfigError("trainable", self.trainable, "a tuple of weight groups' names")
        if self.trainable:
            groups = sorted({weight_group(name) for name in self.layout()})
            unknown = [g for g in self.trainable if g not in groups]
            if unknown:
                raise ConfigError("trainable", unknown[0], f"weight groups of this model: {', '.join(groups)}")
        stages = len(self.horizons) if isinstance(self.horizons, tuple) else -1
        for name in ("horizons", "epochs", "batch", "lr"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or len(values) != stages or stages < 1:
                raise ConfigError(name, values, "one value per curriculum stage, as many as horizons")
            good = (lambda v: number(v) and v > 0) if name == "lr" else (lambda v: whole(v) and v >= 1)
            if not all(good(v) for v in values):
                expected = "numbers > 0" if name == "lr" else "whole numbers >= 1"
                raise ConfigError(name, values, expected)
        return self


CONFIGS = {
    # Half the authors' weights (263k): the edge MLPs, where the time goes, are narrower. On 5,000
    # Boids episodes it beat a 66k-weight model given 40% more time (docs/boids_results.md).
    # The mean over incoming edges, not the paper's sum: trained on 5 Boids agents, the mean's
    # 40-step error on 3 to 40 agents stayed within 0.8-1.3x of its error on 5, where the sum's
    # grew to 6e22 at 40 agents, for 5% more error on 5 agents (15.9 against 15.1;
    # docs/swarm_sizes.md). `--aggregation sum` (or `--config paper`) is the paper's.
    # The kinematic read-out and input noise of 0.3 typical steps: on 2,000 episodes and the same
    # fixed curriculum they lowered the 40-step error by 31% on the authors' Boids variant (2.894
    # -> 1.986, their convention) and by 35% on ours (11.01 -> 7.12, our convention), and the
    # 5-step one by 18% and 29% (docs/ablations.md). `--readout change --input-noise 0` turns
    # both off.
    "default": Config(aggregation="mean", readout="kinematic", input_noise=0.3),
    # SwarmNet+: the default with dropout 0.2. On validation windows of a noisy swarm the central
    # 90% of its MC-dropout futures covered 0.32, 0.38, 0.43, 0.45 and 0.37 of the simulator's at
    # rates 0.05, 0.1, 0.2, 0.3 and 0.5; 0.2 is within 2 points of the best for a validation error
    # 14% lower than 0.3's (docs/swarmnet_plus.md). Every rate is far too narrow without input noise.
    "plus": Config(aggregation="mean", readout="kinematic", input_noise=0.3, dropout=0.2),
    # The demo's: the default's mechanisms at a tenth of its weights (24k) and one epoch a stage,
    # so that --demo is a fixed amount of work of under a minute on two cores.
    "demo": Config(conv=(16, 32, 32), edge=(48, 48), node=(48,), aggregation="mean", readout="kinematic",
                   input_noise=0.3, epochs=(1, 1, 1, 1)),
    # The authors' sizes, training numbers and sum (design.md §4-5): 559k weights.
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
        width = 2 * channels                                  # [h_src, h_dst]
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
    """He-initialised weights for ReLU layers, zero biases, and a near-zero read-out (0.01 of He's
    scale), so that an untrained model predicts about the last state (the copy baseline) and
    learns the change."""
    params = {}
    for name, (shape, fan_in) in config.layout().items():
        if name.endswith((".b", ".score")):
            params[name] = np.zeros(shape, dtype=dtype)
        else:
            std = (0.01 if name == "out.W" else np.sqrt(2.0)) / np.sqrt(fan_in)
            params[name] = (rng.standard_normal(shape) * std).astype(dtype)
    return params


def mlp_layers(params, prefix, count):
    """The (W, b) pairs of an MLP's `count` layers named prefix.0, prefix.1, ... in params."""
    return [(params[f"{prefix}.{i}.W"], params[f"{prefix}.{i}.b"]) for i in range(count)]


# ---- 3. The graph ------------------------------------------------------------------------------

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
        agents = np.flatnonzero(node_kind == ep.AGENT)
        position = np.full(len(node_kind), -1)
        position[agents] = np.arange(len(agents))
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
        return cls(agents, np.flatnonzero(node_kind != ep.AGENT), np.flatnonzero(node_kind == ep.OBSTACLE),
                   src, dst, into_agents, from_nodes, mean_into)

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


@dataclasses.dataclass(frozen=True)
class LayoutTable:
    """The edge layouts of one swarm shape (the same nodes and node kinds; edges that differ from
    episode to episode), padded into arrays so that a batch's edges are gathered without a loop."""
    graphs: list              # one Graph per layout; all share agents, context and obstacles
    src: dict                 # t -> (L, E_max) source node of each edge, padded
    dst: dict                 # t -> (L, E_max) destination agent, padded
    valid: dict               # t -> (L, E_max) which entries are edges

    @classmethod
    def build(cls, graphs):
        src, dst, valid = {}, {}, {}
        for t in EDGE_TYPES:
            counts = np.array([len(g.src[t]) for g in graphs])
            valid[t] = np.arange(counts.max(initial=0))[None, :] < counts[:, None]            # (L, E_max)
            src[t], dst[t] = np.zeros(valid[t].shape, dtype=int), np.zeros(valid[t].shape, dtype=int)
            src[t][valid[t]] = np.concatenate([g.src[t] for g in graphs])
            dst[t][valid[t]] = np.concatenate([g.dst[t] for g in graphs])
        return cls(list(graphs), src, dst, valid)


@dataclasses.dataclass(frozen=True)
class BatchGraph:
    """The edges of a batch whose windows have different edges (a chaser's chase graphs, a
    recording where who sees whom changes): every edge of the batch in one flat list, with sparse
    matrices that sum along them. Edge e of type t runs from node flat_src[t][e] of the batch's
    B*N nodes to agent flat_dst[t][e] of its B*A agents, so one type's edge vectors are one
    (E, H) array for the whole batch. It answers the graph step's questions as Graph does.
    """
    agents: np.ndarray
    context: np.ndarray
    obstacles: np.ndarray
    windows: int
    flat_src: dict            # t -> (E,)
    flat_dst: dict            # t -> (E,)
    into_agents: dict         # t -> (B*A, E) sparse one-hot
    mean_into: dict           # t -> (B*A, E) sparse, one-hot / in-degree
    from_nodes: dict          # t -> (B*N, E) sparse one-hot

    @classmethod
    def build(cls, table, layout, dtype=np.float32):
        """The batch graph of windows whose layouts are table.graphs[layout[b]]; layout (B,)."""
        first = table.graphs[0]
        B, A, N = len(layout), len(first.agents), len(first.agents) + len(first.context)
        flat_src, flat_dst = {}, {}
        window = np.arange(B)[:, None]                                                     # (B, 1)
        for t in EDGE_TYPES:
            valid = table.valid[t][layout]                                                 # (B, E_max)
            flat_src[t] = (table.src[t][layout] + window * N)[valid]                       # (E,)
            flat_dst[t] = (table.dst[t][layout] + window * A)[valid]
        return cls._assemble(first.agents, first.context, first.obstacles, B, flat_src, flat_dst, dtype)

    @classmethod
    def from_edge_types(cls, node_kind, edge_type, dtype=np.float32):
        """The batch graph of windows that share node_kind (N,) but each have their own edges,
        edge_type (B, N, N) (e.g. who sees whom at that moment; robots.py's decentralised swarm)."""
        node_kind, edge_type = np.asarray(node_kind), np.asarray(edge_type)
        B, N = len(edge_type), len(node_kind)
        agents = np.flatnonzero(node_kind == ep.AGENT)
        position = np.full(N, -1)
        position[agents] = np.arange(len(agents))
        flat_src, flat_dst = {}, {}
        for t in EDGE_TYPES:
            window, src, dst = np.nonzero(edge_type == t)                                  # (E,) each
            flat_src[t], flat_dst[t] = window * N + src, window * len(agents) + position[dst]
        return cls._assemble(agents, np.flatnonzero(node_kind != ep.AGENT),
                             np.flatnonzero(node_kind == ep.OBSTACLE), B, flat_src, flat_dst, dtype)

    @classmethod
    def _assemble(cls, agents, context, obstacles, B, flat_src, flat_dst, dtype):
        """The sparse sums along a batch's flat edge lists."""
        from scipy import sparse
        A, N = len(agents), len(agents) + len(context)
        into_agents, mean_into, from_nodes = {}, {}, {}
        for t in EDGE_TYPES:
            edges = np.arange(len(flat_src[t]))
            ones = np.ones(len(edges), dtype=dtype)
            into_agents[t] = sparse.csr_matrix((ones, (flat_dst[t], edges)), shape=(B * A, len(edges)))
            degree = np.maximum(np.bincount(flat_dst[t], minlength=B * A), 1)
            mean_into[t] = sparse.csr_matrix(((1 / degree[flat_dst[t]]).astype(dtype), (flat_dst[t], edges)),
                                             shape=(B * A, len(edges)))
            from_nodes[t] = sparse.csr_matrix((ones, (flat_src[t], edges)), shape=(B * N, len(edges)))
        return cls(agents, context, obstacles, B, flat_src, flat_dst, into_agents, mean_into, from_nodes)

    def has(self, t):
        return len(self.flat_src[t]) > 0

    def part(self, start, stop):
        """The batch graph of windows start .. stop - 1 alone (a micro-batch of this batch): their
        edges, numbered from that part's first node and agent. Edges are stored window by window."""
        A, N = len(self.agents), len(self.agents) + len(self.context)
        stop = min(stop, self.windows)
        flat_src, flat_dst = {}, {}
        for t in EDGE_TYPES:
            first, last = np.searchsorted(self.flat_dst[t], [start * A, stop * A])
            flat_src[t] = self.flat_src[t][first:last] - start * N
            flat_dst[t] = self.flat_dst[t][first:last] - start * A
        return self._assemble(self.agents, self.context, self.obstacles, stop - start, flat_src, flat_dst,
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


# ---- 4. The graph step: forward and backward ---------------------------------------------------

def messages_forward(h, h_agents, layers, graph, t, dropout_p=0.0, rng=None, active=False):
    """Messages along the edges of type t: MLP_t([h_src, h_dst]) for every edge src -> dst.

    h (B, N, C) every node's encoding, h_agents (B, A, C) -> messages (B, E_t, H).
    The first layer acts on a concatenation, and [h_src, h_dst] @ W = h_src @ W[:C] + h_dst @ W[C:],
    so it is applied to the N node vectors first and only then copied onto the E_t edges: N
    products instead of E_t, and E_t grows as N^2.
    """
    (W, b), rest = layers[0], layers[1:]
    C = h.shape[-1]
    from_src, c_src = dense_forward(h, W[:C], b)                   # (B, N, H1), the bias goes here
    from_dst = matmul_last(h_agents, W[C:])                        # (B, A, H1)
    pre = graph.from_sources(from_src, t) + graph.from_destinations(from_dst, t)   # (B, E_t, H1)
    hidden, c_relu = relu_forward(pre, inplace=True)
    hidden, c_drop = dropout_forward(hidden, dropout_p, rng, active)
    messages, c_mlp = mlp_forward(hidden, rest, dropout_p, rng, active)   # (B, E_t, H)
    return messages, (c_src, h_agents, W[C:], c_relu, c_drop, c_mlp, graph, t)


def messages_backward(d_messages, cache):
    """d_messages (B, E_t, H) -> dh (B, N, C), dh_agents (B, A, C), [(dW, db), ...] per layer."""
    c_src, h_agents, W_dst, c_relu, c_drop, c_mlp, graph, t = cache
    d_hidden, rest_grads = mlp_backward(d_messages, c_mlp)
    # In place once d_hidden is mlp_backward's own array (it is the caller's when `rest` is empty).
    d_pre = relu_backward(dropout_backward(d_hidden, c_drop), c_relu, inplace=bool(rest_grads))  # (B, E_t, H1)
    d_from_src = graph.sources_backward(d_pre, t)                   # (B, N, H1): each edge back to its source
    d_from_dst = graph.destinations_backward(d_pre, t)              # (B, A, H1): ... and to its destination
    dh, dW_src, db = dense_backward(d_from_src, c_src)              # (B, N, C)
    dh_agents = matmul_last(d_from_dst, W_dst.T)                    # (B, A, C)
    dW_dst = h_agents.reshape(-1, h_agents.shape[-1]).T @ d_from_dst.reshape(-1, W_dst.shape[1])
    return dh, dh_agents, [(np.concatenate([dW_src, dW_dst]), db)] + rest_grads


def edge_softmax(scores, graph, t):
    """Softmax of the edges' scores among each agent's incoming edges of type t: weights that sum
    to one over every agent's edges. scores (B, E_t), or (E,) on a BatchGraph; so are the weights."""
    top = graph.from_destinations(graph.max_into(scores, t)[..., None], t)[..., 0]   # each edge's agent's max
    exp = np.exp(scores - top)
    total = graph.into_destinations(exp[..., None], t, "sum")      # (B, A, 1)
    return exp / graph.from_destinations(total, t)[..., 0]


def gather_forward(messages, graph, t, aggregation, score=None):
    """Each agent's incoming messages of type t gathered into one vector: (B, E_t, H) -> (B, A, H).

    "sum" and "mean" are fixed weights on the edges (1, and 1 / in-degree). "attention" weighs
    edge e by softmax_e(messages_e . score) over the agent's incoming edges: still an average, so it
    does not grow with the swarm, but one that can single out the few neighbours that matter (the
    one about to collide) where the mean dilutes them by the number of agents. With the score at
    zero, where it starts, it is the mean.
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
    h = x.transpose(0, 2, 1, 3).reshape(B * N, W, D)               # (B*N, W, 4): time runs along axis 1
    c_conv = []
    for i in range(len(config.conv)):
        h, c = conv_time_forward(h, params[f"conv{i}.W"], params[f"conv{i}.b"])   # (B*N, W', C_i)
        h, c_relu = relu_forward(h, inplace=True)
        c_conv.append((c, c_relu))
    h = h.reshape(B, N, -1)                                        # (B, N, C): W' is 1 now (C = 4 without conv)
    h_agents = np.take(h, graph.agents, axis=1)                    # (B, A, C)
    summed, c_msg, c_gather = 0, {}, {}
    for t in edge_types(config):
        if graph.has(t):
            layers = mlp_layers(params, f"edge{t}", len(config.edge))
            messages, c_msg[t] = messages_forward(h, h_agents, layers, graph, t, config.dropout, rng, active)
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
    return prediction, (window.shape, c_conv, c_msg, c_node, c_out, config, graph, scales, c_gather)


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
    (B, W, N, D), c_conv, c_msg, c_node, c_out, config, graph, scales, c_gather = cache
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
        dh_t, dh_agents_t, layer_grads = messages_backward(d_messages, c)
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
    d_window += dx / scales.std
    return d_window, grads


# ---- 5. Rollout: predict many steps, backpropagate through all of them -------------------------

def rollout_forward(window, params, config, graph, scales, steps, context=None, rng=None,
                    active=False, keep=True, input_noise=0.0):
    """Predict `steps` steps by feeding every prediction back in place of the oldest state.

    window (B, W, N, 4); context (B, P, N - A, 4), the goal's and obstacles' states at the predicted
    steps when the data knows them, else they stay where they were -> predictions (B, P, A, 4).
    keep=False drops every step's cache at once (prediction only: memory stays one step's worth).
    input_noise > 0 (SwarmNet+'s sampling, prediction only): at every step the model sees the
    window plus N(0, input_noise^2) in arena units, drawn from `rng`, as the authors' code did;
    the window it feeds forward keeps what was predicted.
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


# ---- 6. Loss, penalty and optimizer -------------------------------------------------------------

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
        # The penalty shrinks the weights of dead units for ever; below the smallest normal float
        # they turn denormal, and every product that reads a denormal runs several times slower
        # (a trained model's step got markedly slower than an untrained one's). Flush them to zero.
        p[np.abs(p) < np.finfo(p.dtype).tiny] = 0


# ---- 7. Windows and splits ---------------------------------------------------------------------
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


def graph_groups(data):
    """Episodes grouped by node layout: [(Graph, episode indices)], one entry for most data sets.

    A batch needs one graph; a file whose episodes differ in node kinds or edges is trained in
    batches drawn from one group at a time.
    """
    E, _, N, _ = data["states"].shape
    kinds = node_kinds(data)
    edges = np.broadcast_to(data["edge_type"], (E, N, N)).reshape(E, N * N)
    layouts, which = np.unique(np.concatenate([kinds, edges], axis=1), axis=0, return_inverse=True)
    return [(Graph.build(layout[:N], layout[N:].reshape(N, N)), np.flatnonzero(which.ravel() == g))
            for g, layout in enumerate(layouts)]


def shape_groups(groups, episodes):
    """graph_groups() gathered by swarm shape (the same nodes and kinds, any edges): [(LayoutTable,
    episode indices, layout (episodes,): each episode's place in the table, -1 if not in it)].
    Windows of one shape can share a batch whatever their edges (a BatchGraph)."""
    shapes = {}
    for graph, members in groups:
        key = (len(graph.agents) + len(graph.context), graph.agents.tobytes(), graph.obstacles.tobytes())
        shapes.setdefault(key, []).append((graph, members))
    result = []
    for layouts in shapes.values():
        layout = np.full(episodes, -1)
        for i, (_, members) in enumerate(layouts):
            layout[members] = i
        result.append((LayoutTable.build([g for g, _ in layouts]), np.sort(np.concatenate([m for _, m in layouts])),
                       layout))
    return result


def node_kinds(data):
    """Every episode's node kinds, (E, N), whichever of the two forms the file gave."""
    E, _, N, _ = data["states"].shape
    return np.broadcast_to(data["node_kind"], (E, N))


def _agent_mask(data):
    return node_kinds(data) == ep.AGENT


def measure_scales(data, episodes, dtype=np.float32):
    """Scales from the given (training) episodes only: no statistic sees a test episode. `data`
    and `episodes` may also be lists, one entry per file (files of different swarm sizes)."""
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


# ---- 8. Training and checkpoints ---------------------------------------------------------------

class TrainingError(RuntimeError):
    """Training became non-finite; the message says where. The last good checkpoint is kept."""


class CheckpointError(ValueError):
    """A checkpoint file is missing, damaged or not a SwarmNet checkpoint; the message says which."""


@dataclasses.dataclass
class Model:
    """What a checkpoint holds: the weights, the sizes they belong to, and the fixed units."""
    params: dict
    config: Config
    scales: Scales
    info: dict = dataclasses.field(default_factory=dict)   # seed, split, data fingerprint, history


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


@dataclasses.dataclass
class TrainingState:
    """Where a training run is, so that it can go on after a stop to the same result as a run that
    never stopped. A checkpoint keeps it beside the best model (`train --resume`).

    Epochs draw their batches from `rng` when they begin; `epoch_rng` is its state at that moment,
    so that an epoch a time budget cut part-way can draw the same batches again and go on after
    the `batch` done ones. `best` and `best_params` are the best of the completed epochs: a
    budget's last, partial epoch may give the checkpoint a better model, but a resumed run picks
    its best as a run without the stop would have.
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
    """The checkpoint's fixed units, each checked: four finite numbers (std and delta > 0, since
    states are divided by them) and a positive finite natural skip."""
    values = {}
    for name in ("mean", "std", "delta", "skip"):
        key = f"scales/{name}"
        value = arrays.get(key)
        shape = () if name == "skip" else (4,)
        if value is None:
            raise CheckpointError(f"'{path}': '{key}' is missing")
        if value.shape != shape or not np.issubdtype(value.dtype, np.floating) or not np.isfinite(value).all():
            what = "a number" if name == "skip" else "four numbers"
            raise CheckpointError(f"'{path}': '{key}' is {value!r}; expected {what}, finite floating point")
        if name != "mean" and not (value > 0).all():
            raise CheckpointError(f"'{path}': '{key}' is {value!r}; expected values > 0 (states are divided by them)")
        values[name] = float(value) if name == "skip" else value
    dt = arrays.get("scales/dt")
    if dt is None or dt.shape != () or not np.isfinite(dt) or not dt > 0:
        found = "missing" if dt is None else repr(dt)
        raise CheckpointError(f"'{path}': 'scales/dt' is {found}; expected the data's dt, a number > 0")
    return Scales(**values, dt=float(dt))


def _weights(path, arrays, prefix, expected):
    """The weights stored under `prefix`, each checked for presence, shape, dtype and values."""
    params = {}
    for name, shape in expected.items():
        value = arrays.get(prefix + name)
        label = f"weight '{name}'" if prefix == "param/" else f"training state '{prefix}{name}'"
        if value is None:
            raise CheckpointError(f"'{path}': {label} is missing")
        if value.shape != shape or not np.issubdtype(value.dtype, np.floating):
            raise CheckpointError(f"'{path}': {label} has shape {value.shape} and dtype "
                                  f"{value.dtype}; expected {shape}, floating point, for this configuration")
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


def batch_gradients(model, states, graph, index, horizon, rng=None, micro_batch=256):
    """Loss and gradients of the batch of windows `index` (B, 2), rolled out `horizon` steps.

    The batch is worked through `micro_batch` windows at a time and the gradients are summed, each
    part weighted by its share: the same numbers as in one go, but every array of a part fits in
    the processor's cache, which is faster than one large batch on a laptop-sized cache. `rng`
    (a numpy Generator) draws the input noise and the dropout masks; it may be None without them.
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


def _batches(parts, config, horizon, batch, rng, shapes=None):
    """Shuffled batches of training windows: [(file, graph, index (B, 2))], each batch within one
    file and one swarm shape. A batch whose windows have different edges gets a BatchGraph, so
    that any mix of edge layouts keeps the configured batch size. `shapes`: each part's
    shape_groups, when the caller has them already."""
    batches = []
    for p, part in enumerate(parts):
        for table, members, layout in (part.shapes if shapes is None else shapes[p]):
            index = window_index(np.intersect1d(members, part.split["train"]), part.states.shape[1],
                                 config.window, horizon)
            index = index[rng.permutation(len(index))]
            for i in range(0, len(index), batch):
                rows = index[i:i + batch]
                which = layout[rows[:, 0]]
                one = (which == which[0]).all()
                batches.append((p, table.graphs[which[0]] if one else BatchGraph.build(table, which), rows))
    order = rng.permutation(len(batches))
    return [batches[i] for i in order]


def clock(seconds):
    """Seconds as minutes and seconds, e.g. 4m07s (progress lines, logs)."""
    minutes, seconds = divmod(int(seconds), 60)
    return f"{minutes}m{seconds:02d}s"


def _stages(config, epoch_scale, steps):
    """The curriculum as [(horizon, epochs, batch, lr)]: stages whose horizon fits in `steps`."""
    return [(h, max(1, round(n * epoch_scale)), b, lr) for h, n, b, lr in
            zip(config.horizons, config.epochs, config.batch, config.lr) if h <= steps - config.window]


@dataclasses.dataclass
class Part:
    """One training file as the loop uses it: its states (float32), graph groups and split."""
    states: np.ndarray                 # (E, T, N, 4)
    groups: list                       # graph_groups(data)
    split: dict                        # "train", "val", "test" -> episode indices

    @property
    def shapes(self):
        return shape_groups(self.groups, len(self.states))


def _as_files(data):
    """One episode dict, or a list of them (files of different swarm sizes): always a list."""
    return list(data) if isinstance(data, (list, tuple)) else [data]


def train(data, config=CONFIGS["default"], seed=0, out=None, epoch_scale=1.0, max_minutes=None,
          log=print, val_windows=2048, split_seed=0, init=None):
    """Train SwarmNet on an episode dict, or a list of them, with the curriculum of `config`;
    returns the best Model.

    Each file's episodes are split into train / validation / test by `split_seed`, fixed by
    default so that trainings with other `seed`s (the weights, the shuffling, dropout) are measured
    on the same test episodes. Several files (e.g. swarms of different sizes) share the scales,
    measured on all their training episodes; a batch holds windows of one file and one node layout.
    The validation score, the normalised MSE at the curriculum's last horizon on (up to
    `val_windows` per file) validation windows, picks the best weights. After every epoch the
    checkpoint `out` is written with the best weights and the state that `resume` goes on from.
    `epoch_scale` multiplies every stage's epochs; after `max_minutes` of wall-clock time training
    stops cleanly with the best model so far. Raises TrainingError (keeping the checkpoint of the
    last good epoch) when the loss, a gradient or the validation score becomes non-finite.

    `init`, a trained Model, fine-tunes it: training starts from its weights and keeps its scales
    (the input normalisation its weights were learned with); `config` must have its architecture
    and usually trains only some weight groups (`config.trainable`).
    """
    files = _as_files(data)
    config = config.for_data(files).check()
    steps = [one["states"].shape[1] for one in files]
    T = min(steps)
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
    dropped = [h for h in config.horizons if h > T - config.window]
    if dropped:
        log(f"note: episodes of {T} steps fit horizons up to {T - config.window}; the stages at horizon "
            f"{', '.join(map(str, dropped))} are left out")
    count = lambda key: sum(len(split[key]) for split in splits)
    counts = ", ".join(f"{n} agents" for n in _agent_counts(files))
    sizes = f" in {len(files)} files ({counts})" if len(files) > 1 else ""
    log(f"training {sum(p.size for p in model.params.values()):,} weights on {count('train')} episodes{sizes} "
        f"({count('val')} validation, {count('test')} test held out), "
        f"{len(_stages(config, epoch_scale, T))} stages, seed {seed}, split seed {split_seed}")
    return _run_curriculum(files, model, state, out, max_minutes, log)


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


def _agent_counts(files):
    """The number of agents in each file's first episode."""
    first_kinds = [np.asarray(one["node_kind"]).reshape(-1, one["states"].shape[2])[0] for one in files]
    return [int((kinds == ep.AGENT).sum()) for kinds in first_kinds]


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


def _validation_score(model, parts, val_indices, horizon):
    """The normalised MSE over every file's validation windows: evaluate_windows per file,
    weighted by how many values each predicted."""
    scores, weights = [], []
    for part, index in zip(parts, val_indices):
        scores.append(evaluate_windows(model, part.states, index, horizon, part.groups))
        weights.append(len(index) * horizon * sum(len(g.agents) * len(m) for g, m in part.groups) / len(part.states))
    if len(scores) == 1:
        return scores[0]
    return float(np.dot(scores, weights) / max(sum(weights), 1e-300))


def _epoch_batches(parts, config, horizon, batch, state, shapes):
    """This epoch's shuffled batches; an epoch a stop cut part-way gets the same batches again
    (the generator's state at the epoch's start is kept), so that resuming continues it exactly."""
    if state.batch == 0:
        state.epoch_rng = state.rng.bit_generator.state
        return _batches(parts, config, horizon, batch, state.rng, shapes)
    now, state.rng.bit_generator.state = state.rng.bit_generator.state, state.epoch_rng
    batches = _batches(parts, config, horizon, batch, state.rng, shapes)
    state.rng.bit_generator.state = now
    return batches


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
    parts = [Part(np.asarray(one["states"], dtype=np.float32), graph_groups(one),
                  {k: np.array(v, dtype=int) for k, v in known["split"].items()})
             for one, known in zip(files, training_files(info))]
    T = min(part.states.shape[1] for part in parts)
    stages = _stages(config, info["epoch_scale"], T)
    val_horizon = min(max(config.horizons), T - config.window)
    val_indices = [np.random.default_rng([info["split_seed"], 1]).permutation(
        window_index(part.split["val"], part.states.shape[1], config.window, val_horizon))[:info["val_windows"]]
        for part in parts]
    planned = sum(n * len(window_index(part.split["train"], part.states.shape[1], config.window, h)) * h
                  for h, n, _, _ in stages for part in parts)
    shapes, done_before = [part.shapes for part in parts], state.done
    while state.stage <= len(stages):
        horizon, epochs, batch, lr = stages[state.stage - 1]
        batches = _epoch_batches(parts, config, horizon, batch, state, shapes)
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
               f"{sum(len(s) for s in shapes)} swarm shapes, which cannot share a batch)" if split_by_shapes else ""))
        if out_of_time:
            log(f"stopping: the budget of {max_minutes} minutes is used up; keeping the best model "
                f"(val {min(score, state.best):.4f})" + (f"; `train --resume` goes on from {out}" if out else ""))
            return model
    return model


def _non_finite(what, state, horizon, lr, out):
    kept = f"; the checkpoint of the last good epoch is kept in {out}" if out and state.best < np.inf else ""
    raise TrainingError(f"training became non-finite ({what}) at stage {state.stage} (horizon {horizon}, "
                        f"learning rate {lr}), epoch {state.epoch}, after {state.done:,} window-steps{kept}. "
                        f"Try a smaller learning rate for that stage (--lr).")


def evaluate_windows(model, states, index, horizon, groups, batch=512):
    """Normalised MSE of the model's `horizon`-step rollouts on the windows `index` (K, 2)."""
    episode_group = np.zeros(len(states), dtype=int)
    for g, (_, members) in enumerate(groups):
        episode_group[members] = g
    total, count = 0.0, 0
    for g, (graph, _) in enumerate(groups):
        rows = index[episode_group[index[:, 0]] == g]
        for i in range(0, len(rows), batch):
            window, future = gather(states, rows[i:i + batch], model.config.window, horizon)
            predictions, _ = rollout_forward(window, model.params, model.config, graph, model.scales,
                                             horizon, future[:, :, graph.context], keep=False)
            total += float(np.sum((predictions - future[:, :, graph.agents]).astype(np.float64) ** 2))
            count += predictions.size
    return total / max(count, 1) / model.scales.skip


# ---- 9. Evaluation and pictures ----------------------------------------------------------------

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


def _rollouts(model, states, groups, episodes, horizon, batch):
    """Batch by batch, the `horizon`-step rollouts of every window of `episodes`: yields
    (graph, history (B, H, N, 4), future (B, P, N, 4), predictions (B, P, A, 4)), the history
    being the H = max(W, REFERENCE_WINDOW) states before the first predicted step, of which the
    model reads the last W."""
    W = model.config.window
    H = max(W, REFERENCE_WINDOW)
    for graph, members in groups:
        index = window_index(np.intersect1d(members, episodes), states.shape[1], H, horizon)
        for i in range(0, len(index), batch):
            history, future = gather(states, index[i:i + batch], H, horizon)
            predictions, _ = rollout_forward(history[:, H - W:], model.params, model.config, graph, model.scales,
                                             horizon, future[:, :, graph.context], keep=False)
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
    constant_velocity.
    """
    if model.config.readout == "kinematic" and not np.isclose(float(data["dt"]), model.scales.dt):
        raise ValueError(f"the model moves positions by dt x velocity with the dt of its training data, "
                         f"{model.scales.dt}; these episodes have dt {float(data['dt'])}")
    states = np.asarray(data["states"], dtype=np.float32)
    T = states.shape[1]
    episodes = np.asarray(episodes)
    skip = measure_scales(data, episodes).skip
    groups = graph_groups(data)
    table = {"episodes": len(episodes), "horizons": {}}
    history = max(model.config.window, REFERENCE_WINDOW)
    for horizon in horizons:
        if T < history + horizon:
            raise ValueError(f"a {horizon}-step evaluation needs episodes of at least "
                             f"{history + horizon} steps; these have {T}")
        agent_error = {name: 0.0 for name, _ in METHODS}          # squared error summed over agents
        node_error = {name: 0.0 for name, _ in METHODS}           # ... over every node
        agent_count = node_count = windows = 0
        input_change = input_count = 0.0
        for graph, window, future, predictions in _rollouts(model, states, groups, episodes, horizon, batch):
            truth = future.astype(np.float64)                          # (B, P, N, 4)
            given = future.copy()                                      # SwarmNet is given the context
            given[:, :, graph.agents] = predictions
            copy, constant = baseline_predictions(window, horizon, float(data["dt"]))
            for name, guess in (("swarmnet", given), ("copy_last", copy), ("constant_velocity", constant)):
                error = (guess - truth) ** 2                           # (B, P, N, 4)
                agent_error[name] += float(error[:, :, graph.agents].sum())
                node_error[name] += float(error.sum())
            agent_count += predictions.size
            node_count += truth.size
            change = np.diff(window[:, -REFERENCE_WINDOW:].astype(np.float64), axis=1)   # (B, 6, N, 4)
            input_change += float(np.vdot(change, change))
            input_count += change.size
            windows += len(window)
        skip_authors = max(input_change / max(input_count, 1), 1e-12)
        table["horizons"][horizon] = {
            "windows": windows,
            "ours": {**{name: e / max(agent_count, 1) / skip for name, e in agent_error.items()}, "skip": skip},
            "authors": {**{name: e / max(node_count, 1) / skip_authors for name, e in node_error.items()},
                        "skip": skip_authors}}
    return table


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
    windows in quarters by how close an agent comes to an obstacle's centre, truth or input)}.
    """
    states, episodes = np.asarray(data["states"], dtype=np.float32), np.asarray(episodes)
    T, W = states.shape[1], max(model.config.window, REFERENCE_WINDOW)
    if T < W + horizon:
        raise ValueError(f"a {horizon}-step breakdown needs episodes of at least {W + horizon} steps; these have {T}")
    skip = measure_scales(data, episodes).skip
    at_step, by_component, per_window, approach = np.zeros(horizon), np.zeros(4), [], []
    for graph, window, future, predictions in _rollouts(model, states, graph_groups(data), episodes, horizon, batch):
        error = (predictions - future[:, :, graph.agents]).astype(np.float64) ** 2 / skip   # (B, P, A, 4)
        at_step += error.mean(axis=(2, 3)).sum(axis=0)
        by_component += error.mean(axis=(1, 2)).sum(axis=0)
        per_window.append(error.mean(axis=(1, 2, 3)))                                       # (B,)
        seen = np.concatenate([window, future], axis=1)[..., :2]                            # (B, W+P, N, 2)
        gaps = seen[:, :, graph.agents, None] - seen[:, :, None, graph.obstacles]           # (B, W+P, A, O, 2)
        approach.append(np.sqrt((gaps ** 2).sum(-1)).min(axis=(1, 2, 3), initial=np.inf))   # (B,)
    per_window, approach = np.concatenate(per_window), np.concatenate(approach)
    n = len(per_window)
    worst = np.sort(per_window)[::-1][:max(1, n // 10)]
    quarters = []
    if np.isfinite(approach).all():
        for part in np.array_split(np.argsort(approach, kind="stable"), 4):
            if len(part):
                quarters.append({"closest": [float(approach[part].min()), float(approach[part].max())],
                                 "windows": len(part), "swarmnet": float(per_window[part].mean())})
    return {"horizon": horizon, "windows": n, "swarmnet": float(per_window.mean()),
            "at_step": {s: float(at_step[s - 1] / n) for s in (1, 2, 5, 10, 20, 40, horizon) if s <= horizon},
            "by_component": dict(zip(("x", "y", "vx", "vy"), (by_component / n).tolist())),
            "worst_tenth": float(worst.sum() / max(per_window.sum(), 1e-300)),
            "by_obstacle_approach": quarters}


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
        return ep.validate(sims.simulate(simulator, episodes, agents=agents, obstacles=meta["obstacles"],
                                           steps=meta["steps"], dt=meta["dt"], seed=seed, params=params,
                                           variant=variant))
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
            f"{clock(time.perf_counter() - started)}")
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


CONVENTION_NAMES = {"ours": "our convention", "authors": "the authors' convention"}
SHORT_NAMES = {"ours": "ours", "authors": "authors'"}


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


def predict_episode(model, data, episode):
    """Roll the model out from an episode's first W states to its end: (T - W, A, 4)."""
    states = np.asarray(data["states"], dtype=np.float32)
    graph = next(g for g, members in graph_groups(data) if episode in members)
    W = model.config.window
    if states.shape[1] < W + 1:
        raise ValueError(f"episodes of {states.shape[1]} steps: a rollout needs at least {W + 1} "
                         f"(the model's window of {W} and one step to predict)")
    window, future = gather(states, np.array([[episode, 0]]), W, len(states[episode]) - W)
    predictions, _ = rollout_forward(window, model.params, model.config, graph, model.scales,
                                     future.shape[1], future[:, :, graph.context], keep=False)
    return predictions[0], graph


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


def obstacle_in_the_way(data, episode, step):
    """Whether an obstacle of `episode` stands between the flock and the goal at `step`: the
    segment from the agents' centre to the goal passes through it, so a prediction from there
    must go round it."""
    kind, now = node_kinds(data)[episode], data["states"][episode, step, :, :2].astype(np.float64)   # (N,), (N, 2)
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
    states, kind = data["states"][episode].astype(np.float64), node_kinds(data)[episode]   # (T, N, 4), (N,)
    radius = ep.meta_param(data["meta"], "obstacle_radius", 1.0)
    truth, predicted = states[-len(predicted):, agents, :2], np.asarray(predicted, dtype=np.float64)[..., :2]
    goal, obstacles = states[0, kind == ep.GOAL, :2], states[0, kind == ep.OBSTACLE, :2]
    gaps = [np.linalg.norm(paths[:, :, None] - obstacles, axis=-1).min(axis=-1, initial=np.inf) - radius
            for paths in (predicted, truth)]                      # (P, A) each: distance to the nearest surface
    ends = [np.linalg.norm(paths[-1] - goal[0], axis=-1).mean() if len(goal) else np.nan for paths in (predicted, truth)]
    return {"goal": tuple(map(float, ends)), "clearance": tuple(float(g.min()) for g in gaps),
            "inside": tuple(float((g < 0).mean()) for g in gaps)}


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


# ---- 10. SwarmNet+: many possible futures ------------------------------------------------------
#
# The paper's SwarmNet+ keeps dropout on at prediction time (Monte-Carlo dropout) and may add
# perceptual noise to its inputs, and rolls out many stochastic futures of one window. The
# samples are the batch axis of one rollout, so S futures cost one batched rollout, not S.

def sample_futures(model, window, graph, steps, samples, rng, context=None, input_noise=0.0, dropout=True):
    """`samples` stochastic rollouts of one window (W, N, 4): dropout on (if the model was
    trained with it and `dropout`), and N(0, input_noise^2) (arena units) added to what the model
    sees at every step. context (P, N - A, 4) as for rollout_forward. -> (S, P, A, 4); with
    neither source of randomness every sample is the deterministic rollout."""
    batch = np.repeat(window[None], samples, axis=0)               # (S, W, N, 4)
    given = None if context is None else np.repeat(context[None], samples, axis=0)
    active = bool(dropout) and model.config.dropout > 0
    predictions, _ = rollout_forward(batch, model.params, model.config, graph, model.scales, steps, given,
                                     rng=rng, active=active, keep=False, input_noise=input_noise)
    return predictions


def sample_episode(model, data, episode, start, steps, samples, rng, input_noise=0.0, dropout=True):
    """sample_futures from the window of `episode` that begins at step `start`: (samples (S, P, A,
    4), truth (P, A, 4), graph). The first predicted step is start + W."""
    states = np.asarray(data["states"], dtype=np.float32)
    E, T = states.shape[:2]
    W = model.config.window
    if not 0 <= episode < E:
        raise ValueError(f"--episode {episode}: expected 0 to {E - 1} (the file has {E} episodes)")
    if not (0 <= start and start + W + steps <= T):
        raise ValueError(f"--start {start} and --steps {steps}: a window of {W} and {steps} steps must fit in "
                         f"episodes of {T} steps (start + {W} + steps <= {T})")
    graph = next(g for g, members in graph_groups(data) if episode in members)
    window, future = gather(states, np.array([[episode, start]]), W, steps)
    futures = sample_futures(model, window[0], graph, steps, samples, rng, future[0][:, graph.context],
                             input_noise, dropout)
    return futures, future[0][:, graph.agents], graph


# How good sampled futures are, against draws of the true distribution of futures (the
# simulator's continuations of the same state). Samples (S, ...) and truths (M, ...) share the
# trailing axes; every score is per trailing entry, so it can be read per step and component.

def interval_coverage(samples, truths, level):
    """The share of the truths (M, ...) inside the central `level` interval of the samples
    (S, ...), per entry (...): `level` for a calibrated sampler, less if it is too narrow."""
    low, high = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
    return ((truths >= low) & (truths <= high)).mean(axis=0)


def crps(samples, truths):
    """The continuous ranked probability score of the samples' distribution (S, ...) at the truths
    (M, ...), averaged over them, per entry: E|X - y| - E|X - X'| / 2 (lower is better; for a
    point forecast it is the mean absolute error). E|X - X'| from the sorted samples,
    2 / S^2 sum_i (2i - S - 1) x_(i), in O(S log S) rather than S^2."""
    S = len(samples)
    to_truth = np.abs(samples[:, None] - truths[None]).mean(axis=(0, 1))          # (...)
    ranks = (2 * np.arange(1, S + 1) - S - 1).reshape((S,) + (1,) * (samples.ndim - 1))
    spread = 2.0 / (S * S) * (ranks * np.sort(samples, axis=0)).sum(axis=0)
    return to_truth - spread / 2


def energy_score(samples, truths):
    """The energy score of sampled positions (S, ..., 2) at true ones (M, ..., 2): E||X - y|| -
    E||X - X'|| / 2, the CRPS of a point in the plane, per entry (...)."""
    norm = lambda d: np.sqrt((d * d).sum(axis=-1))
    to_truth = norm(samples[:, None] - truths[None]).mean(axis=(0, 1))
    spread = norm(samples[:, None] - samples[None]).mean(axis=(0, 1))
    return to_truth - spread / 2


def wasserstein(samples, truths):
    """The 1-Wasserstein distance between two equally many samples (S, ...) and (S, ...) of one
    coordinate, per entry: the mean distance between their sorted values (what
    scipy.stats.wasserstein_distance gives for equal counts, without a loop over the entries)."""
    if len(samples) != len(truths):
        raise ValueError(f"wasserstein: expected as many samples as truths, not {len(samples)} and {len(truths)}")
    return np.abs(np.sort(samples, axis=0) - np.sort(truths, axis=0)).mean(axis=0)


# The four samplers `calibrate` compares: (dropout on, input noise on).
SAMPLERS = {"dropout": (True, False), "input noise": (False, True), "both": (True, True),
            "deterministic": (False, False)}


def calibration(model, data, episodes, windows=50, samples=100, steps=40, input_noise=1.0, seed=0, at=30,
                log=print):
    """SwarmNet+'s futures against the simulator's: for `windows` random windows of `episodes`
    (seeded), `samples` futures of `steps` steps from each sampler (SAMPLERS; the deterministic
    model as a point) and as many continuations of the file's own noisy simulator from the same
    state (sims.continuations, the truth). Returns {sampler: {"coverage50", "coverage90" (P, 4),
    "crps" (P, 4), "energy" (P,), "wasserstein" (2,) at step `at` (or the last, if sooner)}},
    each averaged over the windows, agents and truths; steps 1, ..., P."""
    states = np.asarray(data["states"], dtype=np.float32)
    T, W = states.shape[1], model.config.window
    if T < W + steps:
        raise ValueError(f"--steps {steps}: a window of {W} and {steps} steps must fit in episodes of {T} steps")
    at = min(at, steps)
    rng = np.random.default_rng(seed)
    chosen = np.stack([rng.choice(np.asarray(episodes), windows), rng.integers(0, T - W - steps + 1, windows)], 1)
    scores = {name: {"coverage50": 0.0, "coverage90": 0.0, "crps": 0.0, "energy": 0.0, "wasserstein": 0.0}
              for name in SAMPLERS}
    started = time.perf_counter()
    for i, (episode, start) in enumerate(chosen):
        truths = sims.continuations(data, int(episode), int(start + W - 1), steps, samples, seed=seed + 1 + i)
        graph = next(g for g, members in graph_groups(data) if episode in members)
        truths = truths[:, :, graph.agents].astype(np.float64)     # (M, P, A, 4)
        for name, (dropout, noisy) in SAMPLERS.items():
            futures, _, _ = sample_episode(model, data, int(episode), int(start), steps, samples, rng,
                                           input_noise if noisy else 0.0, dropout)
            futures = futures.astype(np.float64)                  # (S, P, A, 4)
            score = scores[name]
            score["coverage50"] += interval_coverage(futures, truths, 0.5).mean(axis=1) / windows   # (P, 4)
            score["coverage90"] += interval_coverage(futures, truths, 0.9).mean(axis=1) / windows
            score["crps"] += crps(futures, truths).mean(axis=1) / windows
            score["energy"] += energy_score(futures[..., :2], truths[..., :2]).mean(axis=1) / windows   # (P,)
            score["wasserstein"] += wasserstein(futures[:, at - 1, :, :2], truths[:, at - 1, :, :2]).mean(0) / windows
        if (i + 1) % 10 == 0 or i + 1 == windows:
            elapsed = time.perf_counter() - started
            log(f"  {i + 1}/{windows} windows, {clock(elapsed)} elapsed, ~{clock(elapsed / (i + 1) * (windows - i - 1))} left")
    return scores


def format_calibration(scores, at=30):
    """calibration() as text: a row per sampler, averaged over steps, and coverage by step."""
    P = len(next(iter(scores.values()))["coverage50"])
    at = min(at, P)
    lines = ["sampler        cover 50%  cover 90%   CRPS x     y      vx     vy    energy  "
             f"W1 x, y at step {at}"]
    for name, s in scores.items():
        c = s["crps"].mean(axis=0)
        lines.append(f"{name:14s} {s['coverage50'].mean():9.3f} {s['coverage90'].mean():9.3f}  "
                     f"{c[0]:7.3f}{c[1]:7.3f}{c[2]:7.3f}{c[3]:7.3f}  {s['energy'].mean():7.3f}  "
                     f"{s['wasserstein'][0]:6.3f} {s['wasserstein'][1]:6.3f}")
    marks = [p for p in (1, 5, 10, 20, 40) if p <= P]
    lines.append("coverage of the 90% interval (positions) at step " + ", ".join(map(str, marks)) + ":")
    for name, s in scores.items():
        lines.append(f"  {name:14s}" + "".join(f"{s['coverage90'][p - 1, :2].mean():8.3f}" for p in marks))
    lines.append("coverage: the share of the simulator's futures inside the sampler's central interval (a "
                 "calibrated sampler's is the level); CRPS, energy score, W1: lower is better, arena units")
    return "\n".join(lines)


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


# ---- 11. Speed ---------------------------------------------------------------------------------

def forward_flops(config, graph):
    """Multiply-add FLOPs of one step's forward pass for one window (matrix products only; the
    one-hot sums along edges are bookkeeping, not model work, and are not counted)."""
    N, A = len(graph.agents) + len(graph.context), len(graph.agents)
    flops, steps, channels = 0, config.window, 4
    for filters in config.conv:
        steps -= config.kernel - 1
        flops += 2 * N * steps * config.kernel * channels * filters
        channels = filters
    for t in edge_types(config):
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
    return Graph.build(kind, ep.edge_types(kind)), len(kind)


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
    model = Model(init_params(config, rng), config, Scales(0 * unit, unit, unit, 1.0))
    adam = {}

    def step():
        _, grads = batch_gradients(model, states, graph, index, 1, rng)   # rng: the input noise, if any
        _, penalty_grads = l2_forward(model.params, config.weight_decay)
        for name, g in penalty_grads.items():
            grads[name] += g
        adam_update(model.params, grads, adam, 1e-6)

    return batch * _rate(step, seconds), graph


def bench(batch=256, seconds=2.0, log=print):
    """Training speed of both configurations against this machine's own float32 matmul."""
    log(f"training step, 1-step horizon, batch {batch}, 5 agents + goal + obstacle "
        f"(GFLOP/s counts 3x the forward matrix products: forward + backward)")
    log(f"{'config':8} {'weights':>8} {'windows/s':>10} {'GFLOP/s':>8} {'matmul GFLOP/s':>15} {'ratio':>6}")
    rng = np.random.default_rng(0)
    for name in ("default", "paper"):                              # "plus" is the default's speed
        config = CONFIGS[name]
        rate, graph = training_step_rate(config, batch=batch, seconds=seconds)
        achieved = 3 * forward_flops(config, graph) * rate / 1e9
        # The reference: the model's main product, all edges of a batch through one edge layer.
        rows, width = batch * sum(len(s) for s in graph.src.values()), config.edge[0]
        a = rng.standard_normal((rows, width)).astype(np.float32)
        b = rng.standard_normal((width, config.edge[1])).astype(np.float32)
        matmul = 2 * rows * width * config.edge[1] * _rate(lambda: a @ b, seconds) / 1e9
        weights = sum(p.size for p in init_params(config, rng).values())
        log(f"{name:8} {weights:8,} {rate:10,.0f} {achieved:8.1f} {matmul:15.1f} {100 * achieved / matmul:5.0f}%")
    log("time per training window as the swarm grows (default config, batch 64):")
    log(f"{'agents':>6} {'edges':>6} {'ms/window':>10}")
    for agents in (5, 10, 20, 40):
        rate, graph = training_step_rate(CONFIGS["default"], agents=agents, batch=64, seconds=seconds / 2)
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


# ---- 12. Command line --------------------------------------------------------------------------

def demo(seed=0, folder="runs/demo", episodes=800, max_minutes=None, log=print):
    """Make a small Boids data set, train CONFIGS["demo"], print the table, draw a rollout.

    A fixed amount of work (seeded data and training, one epoch at each of the horizons 1, 3, 5
    and 10), so that one machine prints the same table whatever its load; `max_minutes` is a
    budget for those who want one (a budget makes the result depend on the machine's speed).
    """
    os.makedirs(folder, exist_ok=True)
    started = time.perf_counter()
    log(f"1/4 simulating {episodes} Boids episodes (5 agents, a goal, an obstacle), seed {seed}")
    data = sims.simulate("boids", episodes, agents=5, obstacles=1, seed=seed)
    ep.save(os.path.join(folder, "boids.npz"), data)
    data = ep.validate(data)
    budget = "" if max_minutes is None else f", for at most {max_minutes} minutes"
    log(f"2/4 training the demo configuration (the default's mechanisms in narrower layers; one epoch a stage{budget})")
    model = train(data, CONFIGS["demo"], seed=seed, out=os.path.join(folder, "model.npz"), max_minutes=max_minutes,
                  log=log)
    test = np.array(model.info["split"]["test"])
    log("3/4 evaluating on the held-out test episodes")
    table = evaluate(model, data, test, (5, 40))
    log(format_table(table, PAPER_BOIDS, "paper (their data)"))
    log("the paper's figures are the authors' convention on the authors' Boids; these episodes are our "
        "variant's, so they compare only roughly (README, 'Two metrics')")
    picture = os.path.join(folder, "demo.png")
    W = model.config.window
    episode = next((int(e) for e in test if obstacle_in_the_way(data, e, W - 1)), int(test[0]))
    predictions, graph = predict_episode(model, data, episode)
    plot_prediction(data, episode, predictions, graph, W, picture,
                    f"Boids test episode {episode}: SwarmNet's {len(predictions)}-step rollout")
    way = route(data, episode, graph.agents, predictions)
    log(f"4/4 wrote {picture}: test episode {episode}, the first whose obstacle stands between the flock and the "
        f"goal; at the last step the predicted agents are {way['goal'][0]:.1f} from the goal on average (the true "
        f"ones {way['goal'][1]:.1f}); {way['inside'][0]:.0%} of the predicted agent-steps are inside the obstacle "
        f"(the true ones {way['inside'][1]:.0%}), {-way['clearance'][0]:.1f} deep at most")
    beaten = all(row[c]["swarmnet"] < min(row[c]["copy_last"], row[c]["constant_velocity"])
                 for row in table["horizons"].values() for c in ("ours", "authors"))
    result = {**table, "picture": {"episode": episode, **way}, "seed": seed, "episodes_simulated": episodes}
    with open(os.path.join(folder, "demo.json"), "w") as f:
        json.dump(result, f, indent=1)
    log(f"SwarmNet {'beats' if beaten else 'does NOT beat'} both baselines at 5 and 40 steps in both conventions; "
        f"{clock(time.perf_counter() - started)} in all. Files (the table in demo.json) are in {folder}/.")
    return result


def held_out_episodes(model, data, log, split="test"):
    """The test split (or the validation split, to choose settings on) when `data` is a file the
    model was trained on, else every episode."""
    which = trained_on(model, data)
    if which is not None:
        chosen = training_files(model.info)[which]["split"][split]
        name = "test" if split == "test" else "validation"
        log(f"this is the model's training file: evaluating its {len(chosen)} held-out {name} episodes")
        return np.array(chosen)
    return np.arange(len(data["states"]))


# The Config fields that train's flags of the same name set (--weight-decay sets weight_decay).
CONFIG_FLAGS = ("dropout", "aggregation", "readout", "weight_decay", "input_noise", "clip_norm", "conv", "edge",
                "node", "trainable")


def _configure(config, args):
    """The named configuration with the command line's changes, checked by Config.check (whose
    message then names the flag)."""
    changes = {name: tuple(value) if isinstance(value, list) else value
               for name in CONFIG_FLAGS if (value := getattr(args, name)) is not None}
    stages = len(args.horizons or config.horizons)
    if args.epochs and len(args.epochs) != stages:
        raise ValueError(f"--epochs: expected {stages} numbers, one per stage of --horizons")
    for name in ("horizons", "epochs", "batch", "lr"):
        values = getattr(args, name)
        if values is None:
            if len(getattr(config, name)) == stages:
                continue
            values = getattr(config, name)[-1:]                    # a longer or shorter curriculum
        if len(values) not in (1, stages):
            raise ValueError(f"--{name}: expected one number or {stages}, one per stage")
        changes[name] = tuple(values) * (stages if len(values) == 1 else 1)
    try:
        return dataclasses.replace(config, **changes).check()
    except ConfigError as err:
        given = getattr(args, err.field, None)
        if given is None:                                          # not from a flag: the named config's own
            raise
        shown = " ".join(map(str, given)) if isinstance(given, list) else given
        raise ValueError(f"--{err.field.replace('_', '-')} {shown}: expected {err.expected}") from None


def _check_flags(args):
    """Refuse, before any work, flags whose values no run can use; each message names its flag."""
    def need(ok, flag, expected):
        if not ok:
            raise ValueError(f"{flag} {getattr(args, flag[2:].replace('-', '_'))}: expected {expected}")

    finite = lambda v: v is None or np.isfinite(v)
    if args.demo and args.demo_minutes is not None and not args.demo_minutes > 0:
        raise ValueError(f"--max-minutes {args.demo_minutes}: expected a number of minutes > 0")
    for flag in ("--seed", "--split-seed"):
        value = getattr(args, flag[2:].replace("-", "_"), None)
        need(value is None or value >= 0, flag, "a whole number >= 0")
    if args.command == "train":
        need(args.epoch_scale is None or (finite(args.epoch_scale) and args.epoch_scale > 0), "--epoch-scale",
             "a finite number > 0")
        need(args.max_minutes is None or args.max_minutes > 0, "--max-minutes", "a number of minutes > 0")
    if args.command == "eval":
        need(min(args.steps) >= 1, "--steps", "horizons >= 1")
        need(args.sizes is None or min(args.sizes) >= 2, "--sizes", "numbers of agents >= 2")
        need(args.size_episodes >= 1, "--size-episodes", "a whole number >= 1")
        need(args.size_seed >= 0, "--size-seed", "a whole number >= 0")
    if args.command == "sample":
        need(args.samples >= 1, "--samples", "a whole number >= 1")
        need(args.steps >= 1, "--steps", "a whole number >= 1")
        need(finite(args.input_noise) and args.input_noise >= 0, "--input-noise", "a standard deviation >= 0")
        need(args.continuations >= 0, "--continuations", "a whole number >= 0")
    if args.command == "calibrate":
        need(args.windows >= 1, "--windows", "a whole number >= 1")
        need(args.samples >= 2, "--samples", "a whole number >= 2")
        need(args.steps >= 1, "--steps", "a whole number >= 1")
        need(finite(args.input_noise) and args.input_noise >= 0, "--input-noise", "a standard deviation >= 0")
    if args.command == "bench":
        need(args.batch >= 1, "--batch", "a whole number >= 1")
        need(finite(args.seconds) and args.seconds > 0, "--seconds", "a finite number > 0")


def _train_flags(sub):
    """The flags of `train`."""
    p = sub.add_parser("train", help="train on an episode file")
    p.add_argument("--data", required=True, nargs="+",
                   help="episode file(s) (.npz, the format of sims.py); several, e.g. of different swarm sizes, "
                        "are trained on together")
    p.add_argument("--out", required=True, help="checkpoint to write (.npz); the best model so far is kept there")
    p.add_argument("--resume", action="store_true",
                   help="go on with the interrupted training whose checkpoint is --out, with its own settings, "
                        "to the same weights as a run that never stopped")
    p.add_argument("--config", choices=sorted(CONFIGS), default=None,
                   help="default (small, minutes), plus (the default with dropout 0.2, for SwarmNet+'s "
                        "sampling), demo (24k weights, --demo's) or paper (the authors' sizes, 559k weights)")
    p.add_argument("--seed", type=int, default=None, help="seed of the weights, the shuffling and dropout (default 0)")
    p.add_argument("--split-seed", type=int, default=None,
                   help="seed of the train/validation/test split (default 0: fixed, so that trainings with "
                        "other --seed are measured on the same test episodes)")
    p.add_argument("--epoch-scale", type=float, default=None,
                   help="multiply every curriculum stage's epochs by this (default 1)")
    p.add_argument("--max-minutes", type=float, default=None,
                   help="wall-clock budget; training then ends cleanly with its best checkpoint (default none)")
    p.add_argument("--dropout", type=float, default=None, help="dropout probability (SwarmNet+; default: the config's)")
    p.add_argument("--aggregation", choices=AGGREGATIONS, default=None,
                   help="gather each edge type's messages by their sum (the paper's), mean, or attention "
                        "(a learned softmax over each agent's edges; default: the config's)")
    p.add_argument("--readout", choices=READOUTS, default=None,
                   help="change: the decoder gives the change of all four components (the paper's); kinematic: "
                        "of the velocity, and the position moves by dt x the new velocity plus a learned "
                        "correction (default: the config's; kinematic in default, change in paper)")
    p.add_argument("--input-noise", type=float, default=None,
                   help="training only: Gaussian noise on the input windows, its std in units of each "
                        "component's typical one-step change (default: the config's; 0.3 in default, 0 in paper)")
    p.add_argument("--clip-norm", type=float, default=None,
                   help="training only: clip the gradient's L2 norm to this before each Adam step "
                        "(default: the config's, 0 = off)")
    p.add_argument("--horizons", type=int, nargs="+", help="curriculum horizons, e.g. 1 3 5 10 (default: the config's)")
    p.add_argument("--epochs", type=int, nargs="+", help="epochs of each stage, e.g. 10 5 3 3 (default: the config's)")
    p.add_argument("--batch", type=int, nargs="+", help="batch size: one for all stages, or one per stage")
    p.add_argument("--lr", type=float, nargs="+", help="Adam learning rate: one for all stages, or one per stage")
    p.add_argument("--weight-decay", type=float, help="L2 penalty on the MLPs' hidden weights (default: the config's)")
    p.add_argument("--conv", type=int, nargs="+", help="Conv1D filters per layer, e.g. 32 64 128 (default: the config's)")
    p.add_argument("--edge", type=int, nargs="+", help="hidden widths of each edge MLP, e.g. 128 128 128")
    p.add_argument("--node", type=int, nargs="+", help="hidden widths of the node decoder, e.g. 128 128")
    p.add_argument("--init", help="fine-tune this checkpoint: start from its weights and scales, with its "
                                  "configuration (the flags above still apply on top)")
    p.add_argument("--trainable", nargs="+", help="train only these weight groups (conv, edge, node, out), e.g. "
                                                  "node out, the authors' transfer to other swarm sizes "
                                                  "(default: every weight)")
    return p


def _eval_flags(sub):
    """The flags of `eval` and `predict`."""
    p = sub.add_parser("eval", help="normalised MSE against the baselines, in our and the authors' conventions")
    p.add_argument("--model", required=True, nargs="+",
                   help="checkpoint (.npz); several (e.g. one per training seed) give the mean ± standard deviation, "
                        "or with --sizes a table and a line each, on the same fresh episodes")
    p.add_argument("--data", help="episode file; its test split if it is the training file, else all its "
                                  "episodes (not needed with --sizes)")
    p.add_argument("--steps", type=int, nargs="+", default=[5, 40], help="horizons (default 5 40)")
    p.add_argument("--sizes", type=int, nargs="+",
                   help="instead of --data: fresh episodes of each of these numbers of agents, made like the "
                        "model's training data; prints the table and draws error against swarm size")
    p.add_argument("--size-episodes", type=int, default=100, help="episodes per size with --sizes (default 100)")
    p.add_argument("--size-seed", type=int, default=11, help="simulator seed of those episodes (default 11)")
    p.add_argument("--plot", help="picture to write with --sizes (default: beside the model, <model>_sizes.png)")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument("--breakdown", action="store_true",
                   help="also show where the longest horizon's error comes from: by step, by state component, "
                        "worst windows, closeness to obstacles")
    p = sub.add_parser("predict", help="draw a rollout of one episode against the truth")
    p.add_argument("--model", required=True, help="checkpoint (.npz)")
    p.add_argument("--data", required=True, help="episode file (.npz)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--out", required=True, help="picture to write (.png)")


def _sampling_flags(sub):
    """The flags of `sample`, `calibrate` and `bench`."""
    p = sub.add_parser("sample", help="SwarmNet+: many stochastic futures of one episode's window, drawn; the "
                                      "samples are saved beside the picture as .npz")
    p.add_argument("--model", required=True, help="checkpoint (.npz), trained with --dropout for MC dropout")
    p.add_argument("--data", required=True, help="episode file (.npz)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--start", type=int, default=0, help="first step of the input window (default 0)")
    p.add_argument("--samples", type=int, default=100, help="futures to sample (default 100)")
    p.add_argument("--steps", type=int, default=40, help="steps of each future (default 40)")
    p.add_argument("--input-noise", type=float, default=0.0,
                   help="N(0, s^2) on what the model sees at every step, arena units (default 0; the paper: 1)")
    p.add_argument("--no-dropout", action="store_true", help="dropout off: input noise is the only randomness")
    p.add_argument("--highlight", type=int, nargs=2, default=[0, 1], help="the two agents drawn in colour "
                                                                          "(default 0 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the dropout masks and the noise (default 0)")
    p.add_argument("--continuations", type=int, default=0,
                   help="also run the file's own simulator this many times from the window's last state and draw "
                        "its distribution at step 30 over the samples' (default 0: none)")
    p.add_argument("--out", required=True, help="picture to write (.png); FILE.npz gets the samples")
    p = sub.add_parser("calibrate", help="SwarmNet+: how well its sampled futures match the simulator's own "
                                         "noisy continuations, for four samplers")
    p.add_argument("--model", required=True, help="checkpoint (.npz), trained with --dropout")
    p.add_argument("--data", required=True, help="episode file made by sims.py (its meta says the simulator "
                                                 "and its noise); its test split if the model was trained on it")
    p.add_argument("--windows", type=int, default=50, help="random held-out windows (default 50)")
    p.add_argument("--samples", type=int, default=100, help="futures per sampler and window, and as many "
                                                            "continuations (default 100)")
    p.add_argument("--steps", type=int, default=40, help="steps of each future (default 40)")
    p.add_argument("--input-noise", type=float, default=1.0, help="the noisy samplers' input noise, arena "
                                                                  "units (default 1, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the windows, masks and noise (default 0)")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="on the model's training file: its test episodes, or its validation ones to choose "
                        "settings such as the dropout rate on (default test)")
    p.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    p = sub.add_parser("bench", help="training speed against this machine's matrix multiply")
    p.add_argument("--batch", type=int, default=256, help="windows per training batch (default 256)")
    p.add_argument("--seconds", type=float, default=2.0, help="seconds to time each case (default 2)")


def command_line(prog="swarmnet.py"):
    """The parser of every command: (parser, its subcommands, the train command's parser). Another
    program (baselines.py) adds its own flags and commands to them; --resume learns from the train
    parser which flags it refuses."""
    parser = argparse.ArgumentParser(prog=prog,
        description="SwarmNet from scratch: train, evaluate and run a graph network that predicts swarms.",
        epilog="Start with: python swarmnet.py --demo")
    parser.add_argument("--demo", action="store_true",
                        help="simulate a small Boids data set, train, print the table, write runs/demo/demo.png")
    parser.add_argument("--seed", type=int, default=0, help="random seed for --demo (default 0)")
    parser.add_argument("--max-minutes", type=float, default=None, dest="demo_minutes",
                        help="--demo: stop training after this many minutes (default: none; the demo is a fixed "
                             "amount of work, the same table on every run)")
    sub = parser.add_subparsers(dest="command")
    train_parser = _train_flags(sub)
    _eval_flags(sub)
    _sampling_flags(sub)
    return parser, sub, train_parser


# The train flags that --resume takes; every other one it refuses, since the checkpoint has its own.
RESUME_TAKES = ("data", "out", "resume", "max_minutes")


def train_command(args, train_parser, configs, kinds, log):
    for path in args.data:
        if os.path.exists(path) and os.path.exists(args.out) and os.path.samefile(path, args.out):
            raise ValueError(f"--out {args.out} is the --data file {path}: the checkpoint would overwrite "
                             f"the data set; expected another file name")
    sims.check_output(args.out, (".npz",))
    if args.resume:
        defaults = vars(train_parser.parse_args(["--data", "d", "--out", "o"]))
        given = [flag for flag, value in vars(args).items()
                 if flag in defaults and flag not in RESUME_TAKES and value != defaults[flag]]
        if given:
            raise ValueError(f"--resume goes on with the checkpoint's own settings; drop --{given[0].replace('_', '-')}")
        if not os.path.exists(args.out):
            raise ValueError(f"--resume: '{args.out}' does not exist, so there is nothing to resume")
        model = resume(args.out, [ep.load(path) for path in args.data], args.max_minutes, log, kinds)
    else:
        init = None
        if args.init:
            if args.config:
                raise ValueError("--init fine-tunes the checkpoint's own configuration; drop --config")
            init = load_checkpoint(args.init, kinds)
            log(f"fine-tuning {args.init}" + (f": only {', '.join(args.trainable)} train" if args.trainable else ""))
        config = _configure(init.config if init else configs[args.config or "default"], args)
        data = [ep.load(path) for path in args.data]
        model = train(data, config, args.seed or 0, args.out, args.epoch_scale or 1.0, args.max_minutes,
                      log, split_seed=args.split_seed or 0, init=init)
    curve = os.path.splitext(args.out)[0] + "_history.png"
    plot_history(model.info["history"], curve)
    log(f"wrote {args.out} (best validation score {min(r['val'] for r in model.info['history']):.4f}) "
        f"and its learning curve {curve}")


def eval_sizes_command(args, kinds, log):
    if args.data or args.breakdown:
        raise ValueError("--sizes: give no --data or --breakdown (it makes its own data)")
    plot = args.plot or os.path.splitext(args.model[0])[0] + "_sizes.png"
    sims.check_output(plot, (".png",))
    models = [load_checkpoint(path, kinds) for path in args.model]
    tables = evaluate_sizes(models, args.sizes, tuple(args.steps), args.size_episodes, args.size_seed,
                            (lambda t: None) if args.json else log)
    plot_sizes(tables, args.model, plot, f"{args.size_episodes} fresh episodes per size (seed {args.size_seed})")
    if args.json:
        print(json.dumps({"sizes": tables[0], "plot": plot} if len(models) == 1 else
                         {"models": dict(zip(args.model, tables)), "plot": plot}))
    else:
        for path, table in zip(args.model, tables):
            print((f"{path}\n" if len(models) > 1 else "") + format_sizes(table))
        log(f"wrote {plot}")


def eval_command(args, kinds, log):
    if args.sizes:
        return eval_sizes_command(args, kinds, log)
    if not args.data:
        raise ValueError("eval: give --data (an episode file) or --sizes")
    models, data = [load_checkpoint(path, kinds) for path in args.model], ep.load(args.data)
    quiet = (lambda t: None) if args.json else log
    chosen = [held_out_episodes(model, data, quiet if i == 0 else (lambda t: None)) for i, model in enumerate(models)]
    if any(not np.array_equal(chosen[0], c) for c in chosen[1:]):
        raise ValueError("--model: these checkpoints hold different test episodes of this file (other "
                         "split seeds); a mean over them would mix episodes. Train them with one --split-seed")
    tables = [evaluate(model, data, chosen[0], tuple(args.steps)) for model in models]
    table = combine_tables(tables) if len(tables) > 1 else tables[0]
    if len(tables) > 1:
        table["per_model"] = dict(zip(args.model, tables))
    if args.breakdown:
        table["breakdown"] = error_breakdown(models[0], data, chosen[0], max(args.steps))
    paper = paper_reference(data)
    labels = sorted({model.config.LABEL for model in models})
    print(json.dumps({**table, "paper": paper}) if args.json else
          format_table(table, paper, model_label=" / ".join(labels)))
    if not args.json and paper is None:
        print("(the paper's Table I is in the authors' convention on data of the authors' variant: "
              "compare with a file made by `sims.py ... --variant authors`)")
    if args.breakdown and not args.json:
        print(format_breakdown(table["breakdown"]))


def predict_command(args, kinds, log):
    sims.check_output(args.out, (".png",))
    model, data = load_checkpoint(args.model, kinds), ep.load(args.data)
    E = len(data["states"])
    if not 0 <= args.episode < E:
        raise ValueError(f"--episode {args.episode}: expected 0 to {E - 1}")
    which = trained_on(model, data)
    if which is not None and args.episode in training_files(model.info)[which]["split"]["train"]:
        log(f"note: episode {args.episode} is one the model was trained on")
    predictions, graph = predict_episode(model, data, args.episode)
    plot_prediction(data, args.episode, predictions, graph, model.config.window, args.out)
    log(f"wrote {args.out}")


def sample_command(args, kinds, log):
    sims.check_output(args.out, (".png",))
    model, data = load_checkpoint(args.model, kinds), ep.load(args.data)
    if model.config.dropout == 0 and args.input_noise == 0:
        log("note: the model has no dropout and there is no --input-noise: every sample is the same rollout")
    elif model.config.dropout == 0 and not args.no_dropout:
        log("note: the model was trained without dropout, so input noise is the only randomness")
    futures, truth, graph = sample_episode(model, data, args.episode, args.start, args.steps, args.samples,
                                           np.random.default_rng(args.seed), args.input_noise, not args.no_dropout)
    A = len(graph.agents)
    if not all(0 <= a < A for a in args.highlight) or args.highlight[0] == args.highlight[1]:
        raise ValueError(f"--highlight {' '.join(map(str, args.highlight))}: expected two different "
                         f"agents, 0 to {A - 1}")
    arrays = os.path.splitext(args.out)[0] + ".npz"
    saved = {"samples": futures, "truth": truth, "episode": np.int64(args.episode),
             "start": np.int64(args.start), "input_noise": np.float64(args.input_noise),
             "dropout": np.float64(model.config.dropout if not args.no_dropout else 0.0), "seed": np.int64(args.seed)}
    reference = None
    if args.continuations:
        last = args.start + model.config.window - 1
        reference = sims.continuations(data, args.episode, last, args.steps, args.continuations,
                                       seed=args.seed + 1)[:, :, graph.agents]
        saved["continuations"] = reference
    ep.write_npz(arrays, saved)
    plot_samples(data, args.episode, args.start, model.config.window, futures, truth, graph, args.out,
                 tuple(args.highlight), reference=reference)
    log(f"wrote {args.out} and {arrays} (samples {futures.shape}: samples, steps, agents, state)")


def calibrate_command(args, kinds, log):
    model, data = load_checkpoint(args.model, kinds), ep.load(args.data)
    if not (data.get("meta") or {}).get("noise"):
        log("note: the file's simulator has no noise (sims.py --perception-noise / --motor-noise): its "
            "continuations are all one future")
    quiet = (lambda t: None) if args.json else log
    episodes = held_out_episodes(model, data, quiet, args.split)
    scores = calibration(model, data, episodes, args.windows, args.samples, args.steps, args.input_noise,
                         args.seed, log=quiet)
    if args.json:
        print(json.dumps({name: {k: np.asarray(v).tolist() for k, v in sc.items()} for name, sc in scores.items()}))
    else:
        print(format_calibration(scores))


def main(argv=None):
    """The command line of swarmnet.py: exit code 0, 1 (training diverged) or 2 (bad input)."""
    parser, _, train_parser = command_line()
    args = parser.parse_args(argv)
    if not args.demo and args.command is None:
        parser.error("nothing to do: give --demo or one of train, eval, predict, bench")
    return run(args, train_parser)


def run(args, train_parser, configs=CONFIGS, kinds=None, prog="swarmnet.py"):
    """Carry out parsed command-line `args` (command_line's): the exit code. `configs` are what
    --config names (baselines.py gives those of its --arch), `kinds` the model kinds checkpoints
    may hold (load_checkpoint), `prog` the program's name in its messages."""
    log = lambda text: print(text, flush=True)
    reused = reuse_freed_memory()
    try:
        _check_flags(args)
        if args.demo:
            demo(args.seed, max_minutes=args.demo_minutes, log=log)
        elif args.command == "train":
            train_command(args, train_parser, configs, kinds, log)
        elif args.command == "bench":
            log("malloc: freed memory is kept for reuse (glibc)" if reused else
                "malloc: the system's defaults (not glibc, so reuse_freed_memory() does nothing)")
            bench(args.batch, args.seconds, log)
        else:
            {"eval": eval_command, "predict": predict_command, "sample": sample_command,
             "calibrate": calibrate_command}[args.command](args, kinds, log)
    except TrainingError as err:
        print(f"{prog}: training stopped: {err}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
