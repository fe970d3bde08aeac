"""Exact Gaussian-process regression with an ARD squared-exponential kernel.

E independent outputs share the training inputs and are batched over a leading
output axis: one Cholesky factor per output, all computed in one batched call.
The kernel of output e is

    k_e(a, b) = signal_var[e] * exp(-0.5 * sum_d ((a_d - b_d) / lengthscales[e, d])^2)

with a constant prior mean ``y_mean[e]`` and Gaussian observation noise
``noise_var[e]``. Hyperparameters maximise the log marginal likelihood (Adam on
bounded log-parameters) on standardised inputs and targets; after fitting every
exposed quantity is folded back into raw data units, so a caller (e.g. moment
matching through the GP) can use ``X_train``, ``lengthscales``, ``signal_var``,
``noise_var``, ``y_mean``, ``beta`` and ``chol`` directly on raw data.

Linear algebra uses Cholesky factors only (``cholesky``, ``cholesky_solve``,
``cholesky_inverse``): batched LU inverses / solves are unreliable with
two MKL threads on the machines this project targets.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple

import numpy as np
import torch
from torch import Tensor

from vilc_tasks.checks import build_config

__all__ = ["GPConfig", "ExactGP", "se_kernel", "select_subset"]

_DTYPES = {"float32": torch.float32, "float64": torch.float64}
_SUBSETS = ("farthest", "random")
_STATE_KEYS = ("X_train", "lengthscales", "signal_var", "noise_var", "y_mean", "beta", "chol")


@dataclass
class GPConfig:
    """Options of :class:`ExactGP`.

    Bounds are in *standardised* units (inputs and targets scaled to zero mean and
    unit variance per dimension before fitting); the fitted values are reported in
    raw units.

    Attributes:
        iterations: Adam steps on the negative log marginal likelihood (0 keeps the
            initial hyperparameters: lengthscale 1, signal variance 1, noise 0.01).
        lr: Adam learning rate on the unconstrained parameters.
        lengthscale_bounds: (min, max) lengthscale, standardised input units.
        signal_var_bounds: (min, max) signal variance, standardised target units.
        noise_var_bounds: (min, max) noise variance, standardised target units; the
            minimum is the noise floor that keeps the Cholesky factor well conditioned
            (duplicate inputs included).
        dtype: torch dtype of all tensors, ``torch.float64`` or ``torch.float32``
            (the names ``"float64"`` / ``"float32"`` are accepted too).
        max_points: ``None`` fits on all data; else at most this many training
            points are kept (subset of data).
        subset: how the subset is chosen: ``"farthest"`` (farthest-point sampling in
            standardised input space, started from a seeded random point) or
            ``"random"`` (seeded uniform choice without replacement).
        seed: seed of the subset choice.
    """

    iterations: int = 200
    lr: float = 0.05
    lengthscale_bounds: Tuple[float, float] = (1e-2, 1e2)
    signal_var_bounds: Tuple[float, float] = (1e-3, 1e2)
    noise_var_bounds: Tuple[float, float] = (1e-6, 2.0)
    dtype: torch.dtype = torch.float64
    max_points: Optional[int] = None
    subset: str = "farthest"
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 0):
            raise ValueError(f"iterations must be an int >= 0, got {self.iterations!r}")
        if not (isinstance(self.lr, (int, float)) and math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr must be a positive number, got {self.lr!r}")
        for name in ("lengthscale_bounds", "signal_var_bounds", "noise_var_bounds"):
            bounds = getattr(self, name)
            try:
                lo, hi = (float(b) for b in bounds)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a pair (min, max), got {bounds!r}") from None
            if not (0.0 < lo < hi < math.inf):
                raise ValueError(f"{name} must satisfy 0 < min < max < inf, got {bounds!r}")
            setattr(self, name, (lo, hi))
        self.dtype = _DTYPES.get(self.dtype, self.dtype) if isinstance(self.dtype, str) else self.dtype
        if self.dtype not in _DTYPES.values():
            raise ValueError(f"dtype must be torch.float64 or torch.float32 (or their names), got {self.dtype!r}")
        if self.max_points is not None and not (isinstance(self.max_points, int) and self.max_points >= 1):
            raise ValueError(f"max_points must be None or an int >= 1, got {self.max_points!r}")
        if self.subset not in _SUBSETS:
            raise ValueError(f"subset must be one of {list(_SUBSETS)}, got {self.subset!r}")
        if not isinstance(self.seed, int):
            raise ValueError(f"seed must be an int, got {self.seed!r}")


def se_kernel(a: Tensor, b: Tensor, lengthscales: Tensor, signal_var: Tensor) -> Tensor:
    """ARD squared-exponential kernel, batched over E outputs.

    Args:
        a: (..., D) inputs.
        b: (n, D) inputs.
        lengthscales: (E, D), same units as the inputs.
        signal_var: (E,), target units squared.

    Returns:
        (..., E, n) kernel values ``signal_var * exp(-0.5 * |(a - b) / l|^2)``.
    """
    center = b.mean(0)
    b_s = (b - center).unsqueeze(0) / lengthscales.unsqueeze(1)
    k = _kernel_outputs_first(a.reshape(-1, a.shape[-1]), center, b_s, (b_s * b_s).sum(-1), lengthscales, signal_var)
    return k.transpose(0, 1).reshape(a.shape[:-1] + k.shape[::2])


def _kernel_outputs_first(a: Tensor, center: Tensor, b_s: Tensor, b_sq: Tensor, lengthscales: Tensor,
                          signal_var: Tensor) -> Tensor:
    """Kernel (E, m, n) between a (m, D) and pre-scaled b_s = (b - center) / l (E, n, D), b_sq = |b_s|^2 (E, n).

    The outputs-first layout lets one batched matmul per call do the work; centring
    both sides (the kernel is translation invariant) keeps |a|^2 + |b|^2 - 2 a.b from
    cancelling digits when the inputs sit far from the origin.
    """
    a_s = (a - center).unsqueeze(0) / lengthscales.unsqueeze(1)  # (E, m, D)
    sq = torch.baddbmm(b_sq.unsqueeze(1), a_s, b_s.transpose(1, 2), alpha=-2.0) + (a_s * a_s).sum(-1, keepdim=True)
    # Capping the distance keeps exp() out of its (10-100x slower) underflow range; the
    # capped values are ~1e-300 (float64) / ~1e-36 (float32) of the signal variance.
    cap = -2.0 * math.log(torch.finfo(sq.dtype).tiny) - 20.0
    return signal_var[:, None, None] * torch.exp(-0.5 * sq.clamp(0.0, cap))


def select_subset(X: Tensor, m: int, method: str, seed: int) -> Tensor:
    """Indices (m,) of a deterministic subset of the rows of ``X`` (n, D), m < n.

    ``"farthest"``: greedy farthest-point sampling (each new point maximises its
    distance to the chosen ones), starting from a seeded random row; spreads the
    subset over the input space. ``"random"``: seeded uniform choice.
    """
    n = X.shape[0]
    gen = torch.Generator().manual_seed(seed)
    if method == "random":
        return torch.randperm(n, generator=gen)[:m].sort().values
    if method != "farthest":
        raise ValueError(f"subset method must be one of {list(_SUBSETS)}, got {method!r}")
    chosen = torch.empty(m, dtype=torch.long)
    chosen[0] = int(torch.randint(n, (1,), generator=gen))
    dist = ((X - X[chosen[0]]) ** 2).sum(-1)
    for i in range(1, m):
        chosen[i] = int(torch.argmax(dist))
        dist = torch.minimum(dist, ((X - X[chosen[i]]) ** 2).sum(-1))
    return chosen.sort().values


class _Bounded:
    """Map an unconstrained tensor u to lo * (hi / lo) ** sigmoid(u): log-uniform in [lo, hi]."""

    def __init__(self, bounds: Tuple[float, float]):
        self.log_lo, self.log_hi = math.log(bounds[0]), math.log(bounds[1])

    def value(self, u: Tensor) -> Tensor:
        return torch.exp(self.log_lo + (self.log_hi - self.log_lo) * torch.sigmoid(u))

    def raw(self, value: float, shape: Tuple[int, ...], dtype: torch.dtype) -> Tensor:
        frac = (math.log(value) - self.log_lo) / (self.log_hi - self.log_lo)
        frac = min(max(frac, 1e-3), 1.0 - 1e-3)
        return torch.full(shape, math.log(frac / (1.0 - frac)), dtype=dtype)


def _cholesky(A: Tensor, what: str) -> Tensor:
    L, info = torch.linalg.cholesky_ex(A)
    if bool((info > 0).any()):
        raise RuntimeError(
            f"Cholesky factorisation of {what} failed (matrix not positive definite); "
            "raise noise_var_bounds[0] or use dtype=torch.float64"
        )
    return L


def _negative_mll(X: Tensor, Y: Tensor, lengthscales: Tensor, signal_var: Tensor, noise_var: Tensor) -> Tensor:
    """Negative log marginal likelihood per point, summed over outputs; Y (n, E) zero-mean."""
    n = X.shape[0]
    center = X.mean(0)
    X_s = (X - center).unsqueeze(0) / lengthscales.unsqueeze(1)
    K = _kernel_outputs_first(X, center, X_s, (X_s * X_s).sum(-1), lengthscales, signal_var)  # (E, n, n)
    K = K + noise_var[:, None, None] * torch.eye(n, dtype=X.dtype)
    L = _cholesky(K, "the kernel matrix during hyperparameter fitting")
    y = Y.T.unsqueeze(-1)  # (E, n, 1)
    alpha = torch.cholesky_solve(y, L)
    fit = 0.5 * (y * alpha).sum((-2, -1))
    logdet = torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
    return ((fit + logdet).sum() + 0.5 * n * Y.shape[1] * math.log(2.0 * math.pi)) / n


class ExactGP:
    """Exact GP regression with E independent outputs and an ARD SE kernel.

    Fitted attributes (raw data units; available after :meth:`fit` or
    :meth:`load_state_dict`):

    - ``X_train`` (n, D): training inputs (the kept subset with ``max_points``).
    - ``lengthscales`` (E, D), ``signal_var`` (E,), ``noise_var`` (E,), ``y_mean`` (E,).
    - ``beta`` (E, n) = (K + noise_var I)^-1 (Y - y_mean).
    - ``chol`` (E, n, n): lower Cholesky factor of K + noise_var I.
    - ``K_inv`` (E, n, n) = (K + noise_var I)^-1 (from ``chol``).
    - ``train_nll``: final negative log marginal likelihood per point (standardised units).

    Construction: ``ExactGP(config)`` or ``ExactGP(**options)`` with the fields of
    :class:`GPConfig`; unknown options raise ``ValueError``.
    """

    def __init__(self, config: Optional[GPConfig] = None, **options: Any) -> None:
        config = build_config("ExactGP", GPConfig, config, options)
        self.config = config
        self.dtype = config.dtype
        self.train_nll: Optional[float] = None
        self.X_train: Optional[Tensor] = None

    # -- fitting ------------------------------------------------------------------------
    def fit(self, X: Tensor, Y: Tensor) -> "ExactGP":
        """Optimise the hyperparameters on (X, Y) and cache the predictive factors.

        Args:
            X: (n, D) inputs, n >= 2.
            Y: (n, E) targets (one column per independent output).

        Raises:
            ValueError: for wrong shapes or non-finite values.
        """
        X, Y = self._as_tensor(X, "X"), self._as_tensor(Y, "Y")
        if X.ndim != 2:
            raise ValueError(f"X must have shape (n, D), got {tuple(X.shape)}")
        if Y.ndim != 2:
            raise ValueError(f"Y must have shape (n, E) (use Y[:, None] for one output), got {tuple(Y.shape)}")
        if X.shape[0] != Y.shape[0]:
            raise ValueError(f"X has {X.shape[0]} rows but Y has {Y.shape[0]}: they must match")
        if X.shape[0] < 2:
            raise ValueError(f"need at least 2 training points, got {X.shape[0]}")
        for name, t in (("X", X), ("Y", Y)):
            if not bool(torch.isfinite(t).all()):
                raise ValueError(f"{name} contains NaN or inf at rows {_bad_rows(t)}")
        cfg = self.config
        x_mu, x_sd = X.mean(0), _safe_std(X)
        y_mu, y_sd = Y.mean(0), _safe_std(Y)
        Xn, Yn = (X - x_mu) / x_sd, (Y - y_mu) / y_sd
        if cfg.max_points is not None and X.shape[0] > cfg.max_points:
            keep = select_subset(Xn, cfg.max_points, cfg.subset, cfg.seed)
            X, Xn, Yn = X[keep], Xn[keep], Yn[keep]
            # y_mean stays the mean of all data; the kept targets are centred on it.
        E, D = Y.shape[1], X.shape[1]
        ls_map, sf_map, sn_map = (_Bounded(b) for b in
                                  (cfg.lengthscale_bounds, cfg.signal_var_bounds, cfg.noise_var_bounds))
        u_ls = ls_map.raw(1.0, (E, D), self.dtype).requires_grad_()
        u_sf = sf_map.raw(1.0, (E,), self.dtype).requires_grad_()
        u_sn = sn_map.raw(0.01, (E,), self.dtype).requires_grad_()
        opt = torch.optim.Adam([u_ls, u_sf, u_sn], lr=cfg.lr)
        for _ in range(cfg.iterations):
            opt.zero_grad()
            loss = _negative_mll(Xn, Yn, ls_map.value(u_ls), sf_map.value(u_sf), sn_map.value(u_sn))
            loss.backward()
            opt.step()
        with torch.no_grad():
            ls, sf, sn = ls_map.value(u_ls), sf_map.value(u_sf), sn_map.value(u_sn)
            self.train_nll = float(_negative_mll(Xn, Yn, ls, sf, sn))
            self.X_train = X.clone()
            self.lengthscales = ls * x_sd
            self.signal_var = sf * y_sd**2
            self.noise_var = sn * y_sd**2
            self.y_mean = y_mu.clone()
            self._factorise(Yn * y_sd)
        return self

    def _factorise(self, Y_centred: Tensor) -> None:
        """Cache chol, beta and K_inv in raw units from the hyperparameters; Y_centred (n, E)."""
        self._cache_scaled_inputs()
        n = self.X_train.shape[0]
        K = self._cross_kernel(self.X_train) + self.noise_var[:, None, None] * torch.eye(n, dtype=self.dtype)
        self.chol = _cholesky(K, "the training kernel matrix")
        self.beta = torch.cholesky_solve(Y_centred.T.unsqueeze(-1), self.chol).squeeze(-1)
        self.K_inv = torch.cholesky_inverse(self.chol)

    def _cache_scaled_inputs(self) -> None:
        self._X_center = self.X_train.mean(0)
        self._X_scaled = (self.X_train - self._X_center).unsqueeze(0) / self.lengthscales.unsqueeze(1)  # (E, n, D)
        self._X_scaled_sq = (self._X_scaled * self._X_scaled).sum(-1)

    def _cross_kernel(self, x: Tensor) -> Tensor:
        """Kernel (E, m, n) between x (m, D) and the training inputs."""
        return _kernel_outputs_first(x, self._X_center, self._X_scaled, self._X_scaled_sq, self.lengthscales,
                                     self.signal_var)

    # -- prediction -----------------------------------------------------------------------
    @property
    def is_fitted(self) -> bool:
        return self.X_train is not None

    @property
    def input_dim(self) -> int:
        return int(self._require_fitted().shape[1])

    @property
    def output_dim(self) -> int:
        self._require_fitted()
        return int(self.y_mean.shape[0])

    def predict(self, x: Tensor, include_noise: bool = False) -> Tuple[Tensor, Tensor]:
        """Predictive mean and variance at ``x`` (..., D), differentiable w.r.t. ``x``.

        Returns:
            mean (..., E) and variance (..., E) in raw target units; the variance is
            of the latent function, plus ``noise_var`` with ``include_noise``.

        Raises:
            RuntimeError: before :meth:`fit` / :meth:`load_state_dict`.
            ValueError: for a wrong input dimension or non-finite inputs.
        """
        X_train = self._require_fitted()
        x = self._as_tensor(x, "x")
        if x.ndim < 1 or x.shape[-1] != X_train.shape[1]:
            raise ValueError(f"x must have shape (..., {X_train.shape[1]}), got {tuple(x.shape)}")
        if not bool(torch.isfinite(x).all()):
            raise ValueError("x contains NaN or inf")
        k = self._cross_kernel(x.reshape(-1, x.shape[-1]))  # (E, m, n)
        mean = self.y_mean[:, None] + torch.bmm(k, self.beta.unsqueeze(-1)).squeeze(-1)
        var = self.signal_var[:, None] - (torch.bmm(k, self.K_inv) * k).sum(-1)
        var = var.clamp_min(0.0)
        if include_noise:
            var = var + self.noise_var[:, None]
        shape = x.shape[:-1] + (k.shape[0],)
        return mean.T.reshape(shape), var.T.reshape(shape)

    def sample(self, x: Tensor, generator: torch.Generator, include_noise: bool = False) -> Tensor:
        """One draw (..., E) from the marginal predictive at each input of ``x`` (..., D).

        Draws are independent across inputs and outputs (no joint covariance);
        ``include_noise`` samples observations instead of the latent function.
        """
        mean, var = self.predict(x, include_noise=include_noise)
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return mean + var.sqrt() * eps

    # -- persistence ----------------------------------------------------------------------
    def state_dict(self) -> Dict[str, np.ndarray]:
        """Fitted arrays (raw units) as numpy, keyed by attribute name."""
        self._require_fitted()
        return {k: getattr(self, k).detach().cpu().numpy().copy() for k in _STATE_KEYS}

    def load_state_dict(self, state: Dict[str, Any]) -> "ExactGP":
        """Restore :meth:`state_dict`'s arrays; predictions then match the saved GP exactly.

        Raises:
            ValueError: for missing / unexpected keys or inconsistent shapes.
        """
        if set(state) != set(_STATE_KEYS):
            raise ValueError(f"GP state holds {sorted(state)}, expected {sorted(_STATE_KEYS)}")
        t = {k: torch.as_tensor(np.asarray(state[k]), dtype=self.dtype) for k in _STATE_KEYS}
        n, D = t["X_train"].shape if t["X_train"].ndim == 2 else (-1, -1)
        E = t["y_mean"].shape[0] if t["y_mean"].ndim == 1 else -1
        expected = {"X_train": (n, D), "lengthscales": (E, D), "signal_var": (E,), "noise_var": (E,),
                    "y_mean": (E,), "beta": (E, n), "chol": (E, n, n)}
        wrong = {k: tuple(t[k].shape) for k, s in expected.items() if tuple(t[k].shape) != s or min(s) < 1}
        if wrong:
            raise ValueError(f"inconsistent GP state shapes {wrong}; expected {expected} (n, D, E = {n}, {D}, {E})")
        for k, v in t.items():
            setattr(self, k, v)
        self._cache_scaled_inputs()
        self.K_inv = torch.cholesky_inverse(self.chol)
        return self

    # -- helpers ------------------------------------------------------------------------
    def _require_fitted(self) -> Tensor:
        if self.X_train is None:
            raise RuntimeError("ExactGP is not fitted: call fit(X, Y) or load_state_dict() first")
        return self.X_train

    def _as_tensor(self, value: Any, name: str) -> Tensor:
        if isinstance(value, Tensor):
            return value.to(self.dtype)
        try:
            return torch.as_tensor(np.asarray(value, dtype=np.float64), dtype=self.dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a numeric array or tensor: {exc}") from None


def _safe_std(t: Tensor) -> Tensor:
    """Per-column std (biased); columns with (near) zero spread are scaled by 1."""
    sd = t.std(0, unbiased=False)
    return torch.where(sd > 1e-12 * (1.0 + t.abs().amax(0)), sd, torch.ones_like(sd))


def _bad_rows(t: Tensor) -> list:
    rows = (~torch.isfinite(t)).reshape(t.shape[0], -1).any(-1).nonzero().flatten().tolist()
    return rows[:10]
