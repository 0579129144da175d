"""SwarmNet from scratch: layers, model, training, evaluation.
(Model and training sections are being written.)
"""
import numpy as np


# ---- 1. Layers: each forward beside its backward ----
# Shape legend: B batch, W window (time steps in), N nodes, E edges, D state (4), C channels, H hidden, K kernel, M = any leading rows.
#
# Every forward returns (out, cache); every backward takes (dout, cache) and returns the input
# gradient first, then the parameter gradients. Backwards never touch the weights: the optimizer
# does. No function casts: the result dtype is whatever NumPy gives for the dtypes passed in, so
# float32 inputs with float32 params stay float32 end to end.


def dense_forward(x, W, b):
    """Affine layer on the last axis: x (..., C_in), W (C_in, C_out), b (C_out,) -> out (..., C_out).

    Any leading axes (M rows, or B, N, E, ...) are carried through, so the same layer serves
    per-node and per-edge MLPs. The cache keeps x and W; the output is not needed for backward.
    """
    out = x @ W  # (..., C_out)
    out += b  # in place: no second (..., C_out) temporary for the bias
    return out, (x, W)


def dense_backward(dout, cache):
    """Gradients of the affine layer: dout (..., C_out) -> dx (..., C_in), dW (C_in, C_out), db (C_out,).

    Every leading row used the same W and b, so their gradients sum over all rows; flattening the
    leading axes turns that sum into a single 2-D matmul.
    """
    x, W = cache
    dx = dout @ W.T  # (..., C_in)
    dout2 = dout.reshape(-1, W.shape[1])  # (M, C_out)
    dW = x.reshape(-1, W.shape[0]).T @ dout2  # (C_in, C_out)
    db = dout2.sum(axis=0)  # (C_out,)
    return dx, dW, db


def relu_forward(x, inplace=False):
    """ReLU, any shape: x (...) -> out (...), same shape and dtype.

    The cache is the output, not the input: out > 0 is exactly where the gradient passes, and
    keeping out lets `inplace=True` overwrite x (safe when x is a fresh temporary nobody else
    caches, e.g. the result of dense_forward), saving one array per layer.
    """
    out = np.maximum(x, 0, out=x if inplace else None)
    return out, out


def relu_backward(dout, cache):
    """ReLU gradient: dout (...) -> dx (...). Gradient flows only where the output was positive."""
    out = cache
    return np.where(out > 0, dout, 0)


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
    out[m, t] = sum_k x[m, t+k] @ W[k] + b. Placing the K shifted windows side by side on the
    channel axis turns the whole convolution into one dense layer with K*C_in inputs, so all the
    work is a single matmul. The cols are cached because dW needs them.
    """
    M, T, C_in = x.shape
    K, _, C_out = W.shape
    if T < K:
        raise ValueError(f"conv_time needs at least K={K} time steps, got T={T}")
    T_out = T - K + 1
    # Column block k holds x shifted by k; it must match row block k of W.reshape (k-major).
    cols = np.concatenate([x[:, k:k + T_out] for k in range(K)], axis=-1)  # (M, T-K+1, K*C_in)
    W_flat = W.reshape(K * C_in, C_out)  # (K*C_in, C_out)
    out = cols @ W_flat  # (M, T-K+1, C_out)
    out += b
    return out, (cols, W, x.shape)


def conv_time_backward(dout, cache):
    """Gradients of conv_time: dout (M, T-K+1, C_out) -> dx (M, T, C_in), dW (K, C_in, C_out), db (C_out,).

    dW and db are the dense-layer gradients of the im2col form. Each input step fed up to K
    outputs (once per shift), so dx is rebuilt by adding every column block back at its shift.
    """
    cols, W, x_shape = cache
    K, C_in, C_out = W.shape
    T_out = dout.shape[1]
    W_flat = W.reshape(K * C_in, C_out)  # (K*C_in, C_out)
    dout2 = dout.reshape(-1, C_out)  # (M*(T-K+1), C_out)
    dW = (cols.reshape(-1, K * C_in).T @ dout2).reshape(W.shape)  # (K, C_in, C_out)
    db = dout2.sum(axis=0)  # (C_out,)
    dcols = dout @ W_flat.T  # (M, T-K+1, K*C_in)
    dx = np.zeros(x_shape, dtype=dcols.dtype)  # (M, T, C_in)
    for k in range(K):
        dx[:, k:k + T_out] += dcols[..., k * C_in:(k + 1) * C_in]
    return dx, dW, db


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
    for c_dense, c_relu, c_drop in reversed(cache):
        dout = dropout_backward(dout, c_drop)
        dout = relu_backward(dout, c_relu)
        dout, dW, db = dense_backward(dout, c_dense)  # (..., C_in of this layer)
        grads.append((dW, db))
    grads.reverse()
    return dout, grads


# ---- Gradient checking (used by tests and notebooks) ----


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
