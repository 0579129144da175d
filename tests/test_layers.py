"""Layer tests: gradient checks (each with a negative control) and behaviour checks.

Gradient checks run in float64 with central differences; a correct backward must score a
relative error below 1e-6, and a deliberately wrong one must score above 1e-3 on the same checker,
which shows the checker can actually tell them apart.
"""
import numpy as np
import pytest

import gradcheck
import swarmnet as sn

SEED = 20240611
GOOD, BAD = 1e-6, 1e-3


@pytest.fixture
def rng():
    return np.random.default_rng(SEED)


def check_layer(forward, backward, *inputs, rng):
    """Worst relative error between backward's gradients and numerical ones, over all inputs.

    forward(*inputs) -> (out, cache); backward(dout, cache) -> one gradient per input, in order.
    The loss is sum(out * G) for a fixed random G, so dout = G. A gradient of the wrong shape is
    rejected outright (inf) rather than letting broadcasting hide it.
    """
    out, cache = forward(*inputs)
    G = rng.standard_normal(out.shape)
    analytic = backward(G, cache)
    if isinstance(analytic, np.ndarray):
        analytic = (analytic,)
    assert len(analytic) == len(inputs)
    worst = 0.0
    for x, a in zip(inputs, analytic):
        if np.shape(a) != x.shape:
            return np.inf
        numeric = gradcheck.numerical_gradient(lambda: np.sum(forward(*inputs)[0] * G), x)
        worst = max(worst, gradcheck.relative_error(a, numeric))
    return worst


def away_from_zero(rng, shape, gap=1e-3):
    """Random values with |v| >= gap, so a ReLU kink is never inside the difference step."""
    return rng.choice([-1.0, 1.0], size=shape) * rng.uniform(gap, 1.0, size=shape)


# ---- dense ----

def test_dense_gradients(rng):
    x, W, b = rng.standard_normal((2, 3, 4)), rng.standard_normal((4, 5)), rng.standard_normal(5)
    assert check_layer(sn.dense_forward, sn.dense_backward, x, W, b, rng=rng) < GOOD


def test_dense_checker_rejects_leading_dims_forgotten(rng):
    def wrong_backward(dout, cache):
        x, W = cache
        dx = dout @ W.T
        return dx, x[0].T @ dout[0], dout[0].sum(axis=0)  # only the first leading slice

    x, W, b = rng.standard_normal((2, 3, 4)), rng.standard_normal((4, 5)), rng.standard_normal(5)
    assert check_layer(sn.dense_forward, wrong_backward, x, W, b, rng=rng) > BAD


def test_dense_checker_rejects_W_instead_of_W_T(rng):
    def wrong_backward(dout, cache):
        dx, dW, db = sn.dense_backward(dout, cache)
        return dout @ cache[1], dW, db  # square W, so only the values are wrong

    x, W, b = rng.standard_normal((2, 3, 4)), rng.standard_normal((4, 4)), rng.standard_normal(4)
    assert check_layer(sn.dense_forward, wrong_backward, x, W, b, rng=rng) > BAD


# ---- relu ----

def test_relu_gradients(rng):
    x = away_from_zero(rng, (3, 4, 5))
    assert check_layer(sn.relu_forward, sn.relu_backward, x, rng=rng) < GOOD


def test_relu_checker_rejects_gradient_through_negatives(rng):
    x = away_from_zero(rng, (3, 4, 5))
    assert check_layer(sn.relu_forward, lambda dout, cache: dout, x, rng=rng) > BAD


def test_relu_inplace_matches_copy(rng):
    x = rng.standard_normal((4, 6))
    expected, _ = sn.relu_forward(x)
    out, cache = sn.relu_forward(x, inplace=True)
    assert out is x
    np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(cache, expected > 0)     # the mask, where the gradient passes


# ---- dropout ----

def dropout_fixed_mask(p):
    """Forward whose every call draws the same mask: a fresh Generator with the same seed."""
    return lambda x: sn.dropout_forward(x, p, np.random.default_rng(SEED + 1), True)


def test_dropout_gradients(rng):
    x = rng.standard_normal((4, 6))
    forward = dropout_fixed_mask(0.3)
    _, mask = forward(x)
    assert 0 < np.count_nonzero(mask) < mask.size  # the check must cover both kinds of entry
    assert check_layer(forward, sn.dropout_backward, x, rng=rng) < GOOD


def test_dropout_checker_rejects_missing_scale(rng):
    x = rng.standard_normal((4, 6))
    wrong_backward = lambda dout, mask: dout * (mask > 0)  # forgets the 1/(1-p)
    assert check_layer(dropout_fixed_mask(0.3), wrong_backward, x, rng=rng) > BAD


def test_dropout_inactive_is_identity(rng):
    x = rng.standard_normal((5, 3))
    for active, p in [(False, 0.5), (True, 0.0)]:
        out, cache = sn.dropout_forward(x, p, rng, active)
        assert out is x
        dout = rng.standard_normal(x.shape)
        assert sn.dropout_backward(dout, cache) is dout


def test_dropout_keeps_mean(rng):
    x = rng.uniform(1.0, 2.0, size=(400, 500))
    out, _ = sn.dropout_forward(x, 0.5, rng, True)
    assert 0.4 < np.mean(out == 0) < 0.6
    assert abs(out.mean() - x.mean()) < 0.02 * x.mean()


@pytest.mark.parametrize("p", [1.0, -0.1])
def test_dropout_rejects_bad_p(rng, p):
    with pytest.raises(ValueError, match="dropout"):
        sn.dropout_forward(np.ones(3), p, rng, True)


# ---- conv_time ----

def conv_inputs(rng, M=3, T=7, C_in=4, K=3, C_out=5):
    return (rng.standard_normal((M, T, C_in)), rng.standard_normal((K, C_in, C_out)),
            rng.standard_normal(C_out))


def test_conv_time_gradients(rng):
    assert check_layer(sn.conv_time_forward, sn.conv_time_backward, *conv_inputs(rng), rng=rng) < GOOD


def test_conv_time_checker_rejects_all_slices_at_shift_zero(rng):
    def forward(x, W, b):  # keeps what the buggy backward needs, without peeking at the cache
        out, cache = sn.conv_time_forward(x, W, b)
        return out, (cache, x.shape, W)

    def wrong_backward(dout, wrapped):
        cache, x_shape, W = wrapped
        _, dW, db = sn.conv_time_backward(dout, cache)
        K, C_in, _ = W.shape
        dcols = dout @ W.reshape(K * C_in, -1).T
        dx = np.zeros(x_shape)
        for k in range(K):
            dx[:, :dout.shape[1]] += dcols[..., k * C_in:(k + 1) * C_in]  # bug: shift ignored
        return dx, dW, db

    assert check_layer(forward, wrong_backward, *conv_inputs(rng), rng=rng) > BAD


def test_conv_time_checker_rejects_a_shift_off_by_one(rng):
    def forward(x, W, b):
        out, cache = sn.conv_time_forward(x, W, b)
        return out, (cache, x.shape, W)

    def wrong_backward(dout, wrapped):
        cache, (M, T, C_in), W = wrapped
        _, dW, db = sn.conv_time_backward(dout, cache)
        K = W.shape[0]
        dcols = dout @ W.reshape(K * C_in, -1).T                  # (M, T-K+1, K*C_in)
        dx = np.zeros((M, (T + 1) * C_in))                         # room for one step past the end
        for t in range(dout.shape[1]):
            dx[:, (t + 1) * C_in:(t + 1 + K) * C_in] += dcols[:, t]   # bug: steps t+1..t+K, not t..t+K-1
        return dx[:, :T * C_in].reshape(M, T, C_in), dW, db

    assert check_layer(forward, wrong_backward, *conv_inputs(rng), rng=rng) > BAD


def conv_reference(x, W, b):
    """Obviously correct, slow: the defining sum written as loops."""
    M, T, C_in = x.shape
    K, _, C_out = W.shape
    out = np.zeros((M, T - K + 1, C_out))
    for m in range(M):
        for t in range(T - K + 1):
            for o in range(C_out):
                total = b[o]
                for k in range(K):
                    for c in range(C_in):
                        total += x[m, t + k, c] * W[k, c, o]
                out[m, t, o] = total
    return out


def test_conv_time_matches_loop_reference():
    # Small integers: every product and sum is exact, and the (t, k, c) roles are easy to trace.
    x = (np.arange(2 * 6 * 3).reshape(2, 6, 3) % 7) - 3.0
    W = (np.arange(3 * 3 * 2).reshape(3, 3, 2) % 5) - 2.0
    b = np.array([10.0, -20.0])
    out, _ = sn.conv_time_forward(x, W, b)
    assert out.shape == (2, 4, 2)
    np.testing.assert_array_equal(out, conv_reference(x, W, b))


@pytest.mark.parametrize("taps, expected", [
    ((0, 0, 1), lambda x: x[:, 2:]),                            # pick the latest step
    ((0, -1, 1), lambda x: x[:, 2:] - x[:, 1:-1]),              # first difference (velocity)
])
def test_conv_time_paper_filters(rng, taps, expected):
    x = rng.standard_normal((2, 7, 4))
    W = np.array(taps, dtype=float)[:, None, None] * np.eye(4)  # same tap on every channel
    out, _ = sn.conv_time_forward(x, W, np.zeros(4))
    np.testing.assert_allclose(out, expected(x), rtol=0, atol=1e-12)


def test_conv_time_rejects_short_input(rng):
    with pytest.raises(ValueError, match="time steps"):
        sn.conv_time_forward(np.ones((2, 2, 4)), np.ones((3, 4, 5)), np.zeros(5))


# ---- float32 stays float32 ----

def test_dense_and_conv_keep_float32(rng):
    f32 = lambda *shape: rng.standard_normal(shape).astype(np.float32)
    out, cache = sn.dense_forward(f32(2, 3, 4), f32(4, 5), f32(5))
    assert out.dtype == np.float32
    assert all(g.dtype == np.float32 for g in sn.dense_backward(f32(2, 3, 5), cache))
    out, cache = sn.conv_time_forward(f32(3, 7, 4), f32(3, 4, 5), f32(5))
    assert out.dtype == np.float32
    assert all(g.dtype == np.float32 for g in sn.conv_time_backward(f32(3, 5, 5), cache))
    out, cache = sn.mlp_forward(f32(6, 4), [(f32(4, 8), f32(8))], 0.3, rng, True)
    assert out.dtype == np.float32
    dx, [(dW, db)] = sn.mlp_backward(f32(6, 8), cache)
    assert dx.dtype == dW.dtype == db.dtype == np.float32


# ---- mlp ----

def mlp_case(rng):
    sizes = [4, 6, 5, 3]
    x = rng.standard_normal((2, 3, sizes[0]))
    params = []
    for c_in, c_out in zip(sizes[:-1], sizes[1:]):
        params += [rng.standard_normal((c_in, c_out)), rng.standard_normal(c_out)]
    return x, params


def mlp_forward_flat(x, *params):
    """mlp_forward with flat (W, b, W, b, ...) inputs and a fixed dropout mask per call."""
    layers = list(zip(params[0::2], params[1::2]))
    return sn.mlp_forward(x, layers, 0.3, np.random.default_rng(SEED + 2), True)


def flatten_grads(backward):
    def flat(dout, cache):
        dx, grads = backward(dout, cache)
        return (dx, *[g for pair in grads for g in pair])
    return flat


def test_mlp_gradients(rng):
    x, params = mlp_case(rng)
    error = check_layer(mlp_forward_flat, flatten_grads(sn.mlp_backward), x, *params, rng=rng)
    assert error < GOOD


def test_mlp_checker_rejects_skipped_relu_mask(rng):
    def wrong_mlp_backward(dout, cache):
        grads = []
        for i, (c_dense, c_relu, c_drop) in reversed(list(enumerate(cache))):
            dout = sn.dropout_backward(dout, c_drop)
            if i != 1:  # bug: the middle layer's ReLU mask is skipped
                dout = sn.relu_backward(dout, c_relu)
            dout, dW, db = sn.dense_backward(dout, c_dense)
            grads.append((dW, db))
        return dout, grads[::-1]

    x, params = mlp_case(rng)
    error = check_layer(mlp_forward_flat, flatten_grads(wrong_mlp_backward), x, *params, rng=rng)
    assert error > BAD


# ---- the gradient checker itself ----

def test_numerical_gradient_known_function_and_restores_input(rng):
    x = rng.standard_normal((3, 4))
    before = x.copy()
    numeric = gradcheck.numerical_gradient(lambda: np.sum(x ** 3), x)
    np.testing.assert_array_equal(x, before)  # bit-for-bit, not just close
    assert gradcheck.relative_error(3 * x ** 2, numeric) < GOOD


def test_relative_error_is_scale_free():
    a, n = np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.1])
    assert gradcheck.relative_error(a, n) == pytest.approx(gradcheck.relative_error(1e-8 * a, 1e-8 * n))
    assert gradcheck.relative_error(np.zeros(3), np.zeros(3)) == 0.0
