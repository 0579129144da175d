"""gradcheck.py: the independent truth every hand-written backward is tested against.

A central difference of the loss, one weight at a time, in float64; the tests and notebooks
compare each backward's gradient with it by a relative error, and a deliberately wrong backward
(a negative control) must fail the same comparison.
"""
import numpy as np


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
