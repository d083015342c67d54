"""A small MLP policy whose forward pass gives the same bits on every x86-64 CPU.

Why: torch's and numpy's matrix products (MKL, OpenBLAS, oneDNN) pick their kernels by the
CPU's instruction set (SSE4.2, AVX2, AVX-512); each kernel sums in its own order and may fuse
multiply-adds, so one policy gives actions that differ in the last bits from one CPU to the
next, and an episode of a pushed humanoid amplifies them into another return (2.2 % on a
shipped policy between an AMD EPYC and an Intel Xeon, both with torch 2.13's MKL).

Here every step is one IEEE 754 operation on float64 arrays (an elementwise multiply, add,
subtract, divide, square root, maximum, rounding to an integer or scaling by a power of two),
which every CPU rounds the same way whatever vector width numpy uses, and this code fixes the
order of every sum:

- a matrix-vector product is the elementwise products followed by a pairwise sum over the
  input axis in a fixed binary tree (:func:`tree_sum`), never BLAS;
- exp is Cody-Waite range reduction by ln 2 and a degree-13 Taylor polynomial by Horner's rule
  (:func:`exp`), within a few ulp of the correctly rounded value;
- tanh is (1 - e^(-2|x|)) / (1 + e^(-2|x|)) with the sign restored (:func:`tanh`).

The weights are the trained float32 weights, exactly, in float64; the arithmetic is float64.
The actions therefore differ from torch's float32 forward pass by about 1e-7 (relative), the
size of the CPU-to-CPU differences, but are the same on every CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ACTIVATIONS", "MlpPolicy", "exp", "matvec", "tanh", "tree_sum"]

#: The hidden layers' activation functions the forward pass implements.
ACTIVATIONS: tuple[str, ...] = ("tanh", "relu")

_INV_LN2 = 1.4426950408889634  # 1 / ln 2
_LN2_HI = 6.93147180369123816490e-01  # ln 2 to 32 bits: k * _LN2_HI is exact for |k| < 2^20
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_EXP_DEGREE = 13  # |r| <= ln(2) / 2: r^14 / 14! < 2e-18 relative
_TAYLOR = tuple(1.0 / math.factorial(k) for k in range(_EXP_DEGREE + 1))
_EXP_MIN, _EXP_MAX = -708.0, 709.0  # e^x stays a normal float64


def tree_sum(terms: np.ndarray) -> np.ndarray:
    """Sum over the last axis in a fixed binary tree: (…, n) -> (…,).

    The columns are padded with zeros to a power of two and halved by elementwise adds,
    ``t[..., :h] + t[..., h:]``, until one is left: the order of the additions depends on n
    alone, never on the CPU or the memory layout.
    """
    t = np.asarray(terms, dtype=np.float64)
    n = t.shape[-1]
    if n == 0:
        return np.zeros(t.shape[:-1])
    width = 1 << (n - 1).bit_length()
    if width != n:
        t = np.concatenate([t, np.zeros((*t.shape[:-1], width - n))], axis=-1)
    while width > 1:
        width //= 2
        t = t[..., :width] + t[..., width:]
    return t[..., 0]


def matvec(W: np.ndarray, x: np.ndarray) -> np.ndarray:
    """W x for W (m, n) and x (n,), as elementwise products and a :func:`tree_sum`."""
    return tree_sum(W * x)


def exp(x: np.ndarray) -> np.ndarray:
    """e^x elementwise, from IEEE basic operations only (module docs); x clipped to [-708, 709].

    x = k ln 2 + r with k = rint(x / ln 2) and |r| <= ln(2) / 2 (ln 2 split in two parts so
    that r is exact to double precision); e^r by its Taylor polynomial of degree 13 in Horner
    form; e^x = 2^k e^r by ``ldexp``, which is exact.
    """
    x = np.clip(np.asarray(x, dtype=np.float64), _EXP_MIN, _EXP_MAX)
    k = np.rint(x * _INV_LN2)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, _TAYLOR[_EXP_DEGREE])
    for c in _TAYLOR[_EXP_DEGREE - 1 :: -1]:
        p = p * r + c
    return np.ldexp(p, k.astype(np.int64))


def tanh(x: np.ndarray) -> np.ndarray:
    """tanh elementwise from :func:`exp`: sign(x) (1 - e^(-2|x|)) / (1 + e^(-2|x|)).

    Its absolute error is below 1e-15 everywhere (the relative error grows near 0, where the
    value itself is below the error of a float32 weight).
    """
    x = np.asarray(x, dtype=np.float64)
    t = exp(-2.0 * np.abs(x))
    y = (1.0 - t) / (1.0 + t)
    return np.where(x < 0.0, -y, y)


def _activate(x: np.ndarray, activation: str) -> np.ndarray:
    return tanh(x) if activation == "tanh" else np.maximum(x, 0.0)


@dataclass(frozen=True, eq=False)
class MlpPolicy:
    """A deterministic MLP policy with its frozen observation normalization (float64).

    action = clip(head(h_L), low, high), h_0 = clip((obs - mean) / sqrt(var + eps), ±clip),
    h_{i+1} = act(W_i h_i + b_i) for the hidden layers and head(h) = W h + b (PPO: the mean of
    the Gaussian) or, with ``squash``, low + (tanh(W h + b) + 1) (high - low) / 2 (SAC).

    Attributes:
        weights: the layers' weight matrices W_i, shape (out, in), hidden layers first.
        biases: their biases b_i, shape (out,).
        activation: the hidden layers' activation, one of :data:`ACTIVATIONS`.
        squash: tanh on the output and rescaling to [low, high] (SAC) instead of a clip (PPO).
        action_low, action_high: the action space's bounds.
        obs_mean, obs_var: the observation normalization's running statistics (None: raw
            observations).
        obs_epsilon, obs_clip: its epsilon and its clip of the normalized observation.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    activation: str
    squash: bool
    action_low: np.ndarray
    action_high: np.ndarray
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    obs_epsilon: float = 1e-8
    obs_clip: float = 10.0

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"MlpPolicy.activation must be one of {ACTIVATIONS}, got {self.activation!r}"
            )
        if len(self.weights) < 1 or len(self.weights) != len(self.biases):
            raise ValueError(
                f"MlpPolicy needs one bias per weight matrix and at least one layer, got "
                f"{len(self.weights)} weights and {len(self.biases)} biases"
            )
        weights = tuple(np.array(w, dtype=np.float64) for w in self.weights)
        biases = tuple(np.array(b, dtype=np.float64) for b in self.biases)
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(
                    f"MlpPolicy layer {i}: weights (out, in) and bias (out,) required, got "
                    f"{w.shape} and {b.shape}"
                )
            if i > 0 and w.shape[1] != weights[i - 1].shape[0]:
                raise ValueError(
                    f"MlpPolicy layer {i} takes {w.shape[1]} inputs, layer {i - 1} gives "
                    f"{weights[i - 1].shape[0]}"
                )
        n_in, n_out = weights[0].shape[1], weights[-1].shape[0]
        low = np.array(self.action_low, dtype=np.float64).reshape(-1)
        high = np.array(self.action_high, dtype=np.float64).reshape(-1)
        if low.shape != (n_out,) or high.shape != (n_out,) or not np.all(low <= high):
            raise ValueError(
                f"MlpPolicy action bounds must be ({n_out},) with low <= high, got "
                f"{low.shape} and {high.shape}"
            )
        if (self.obs_mean is None) != (self.obs_var is None):
            raise ValueError("MlpPolicy: give both obs_mean and obs_var, or neither")
        mean = var = None
        if self.obs_mean is not None and self.obs_var is not None:
            mean = np.array(self.obs_mean, dtype=np.float64).reshape(-1)
            var = np.array(self.obs_var, dtype=np.float64).reshape(-1)
            if mean.shape != (n_in,) or var.shape != (n_in,) or np.any(var < 0.0):
                raise ValueError(
                    f"MlpPolicy observation statistics must be ({n_in},) with var >= 0, got "
                    f"{mean.shape} and {var.shape}"
                )
        if not (self.obs_epsilon >= 0.0 and self.obs_clip > 0.0):
            raise ValueError(
                f"MlpPolicy: obs_epsilon >= 0 and obs_clip > 0 required, got "
                f"{self.obs_epsilon} and {self.obs_clip}"
            )
        for name, value in (
            ("weights", weights),
            ("biases", biases),
            ("action_low", low),
            ("action_high", high),
            ("obs_mean", mean),
            ("obs_var", var),
        ):
            object.__setattr__(self, name, value)

    @property
    def observation_size(self) -> int:
        """Length of the observation the policy takes."""
        return int(self.weights[0].shape[1])

    @property
    def action_size(self) -> int:
        """Length of the action it returns."""
        return int(self.weights[-1].shape[0])

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """The normalized observation h_0 (float64)."""
        x = np.asarray(obs, dtype=np.float64).reshape(-1)
        if x.shape != (self.observation_size,):
            raise ValueError(
                f"MlpPolicy takes an observation of shape ({self.observation_size},), got "
                f"{np.shape(obs)}"
            )
        if self.obs_mean is None or self.obs_var is None:
            return x
        z = (x - self.obs_mean) / np.sqrt(self.obs_var + self.obs_epsilon)
        return np.clip(z, -self.obs_clip, self.obs_clip)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one raw observation, float32 of shape (action_size,)."""
        h = self.normalize(obs)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = matvec(w, h) + b
            if i < last:
                h = _activate(h, self.activation)
        if self.squash:
            half_range = 0.5 * (self.action_high - self.action_low)
            action = self.action_low + (tanh(h) + 1.0) * half_range
        else:
            action = np.clip(h, self.action_low, self.action_high)
        return action.astype(np.float32)
