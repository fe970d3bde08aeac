"""Probabilistic ensemble of neural networks (PENN; Chua et al. 2018, thesis ch. 11).

E members, each an MLP with a Gaussian head: mean and log-variance of the
target given the input. The log-variance is soft-bounded between learnt
limits (``max_logvar``, ``min_logvar``) with softplus, so a member cannot
claim arbitrarily small or large noise; the limits are pulled together by a
small regulariser. Inputs and targets are normalised with statistics fitted
on the training data. Each member trains on its own bootstrap resample;
training stops early on a holdout split.

Members are evaluated in one batched matmul per layer over the stacked weights
up to ``PENN.BATCHED_ROWS`` rows per member (a fit's minibatches, the fast
planner), and in a plain Python loop of ``F.linear`` calls above it (the
thesis planner's 800 rows per member), where on 2 CPU cores the loop beats
``bmm`` / ``einsum`` (PLATFORM.md). Inputs may be shared by all members, (N, in),
or given per member, (E, N, in), the layout trajectory sampling uses.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

PathLike = Union[str, Path]
ACTIVATIONS = {"relu": F.relu, "silu": F.silu}
_META_KEY = "__penn__"


@dataclass(frozen=True)
class PENNConfig:
    """Architecture of a :class:`PENN`.

    Attributes:
        in_dim: input size.
        out_dim: target size.
        ensemble_size: number E of members.
        hidden: hidden layer widths.
        activation: "relu" or "silu".
    """

    in_dim: int
    out_dim: int
    ensemble_size: int = 5
    hidden: Tuple[int, ...] = (256, 256, 256)
    activation: str = "silu"

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.in_dim <= 0 or self.out_dim <= 0 or self.ensemble_size <= 0 or any(h <= 0 for h in self.hidden):
            raise ValueError(f"PENN dimensions must be positive: {self}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; valid ones are {sorted(ACTIVATIONS)}")


@dataclass
class FitConfig:
    """Training options of :meth:`PENN.fit`.

    Attributes:
        max_epochs: epochs at most.
        batch_size: minibatch rows per member.
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        holdout: fraction of the data held out for early stopping (0 = none).
        patience: epochs without holdout improvement before stopping.
        logvar_reg: weight of the log-variance bound regulariser.
    """

    max_epochs: int = 50
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    holdout: float = 0.1
    patience: int = 5
    logvar_reg: float = 0.01


class PENN(nn.Module):
    """Probabilistic ensemble: E Gaussian MLPs, inputs/targets normalised.

    Args:
        config: the architecture.
        seed: seed of the weight initialisation.
    """

    #: torch's multi-tensor Adam: the same updates as its default one-tensor-at-a-time loop on
    #: CPU, in fewer calls (the fit's step cost is mostly per-call overhead at small batches)
    ADAM_OPTIONS: Dict[str, Any] = {"foreach": True}
    #: rows per member up to which the forward pass batches all members (see ``_forward_normalised``)
    BATCHED_ROWS: int = 400

    def __init__(self, config: PENNConfig, seed: int = 0) -> None:
        super().__init__()
        self.config = config
        E = config.ensemble_size
        sizes = (config.in_dim, *config.hidden, 2 * config.out_dim)
        gen = torch.Generator().manual_seed(int(seed))
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter((torch.rand(E, fan_out, fan_in, generator=gen) * 2 - 1) * bound))
            self.biases.append(nn.Parameter((torch.rand(E, fan_out, generator=gen) * 2 - 1) * bound))
        self.max_logvar = nn.Parameter(torch.full((config.out_dim,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((config.out_dim,), -10.0))
        self.register_buffer("x_mean", torch.zeros(config.in_dim))
        self.register_buffer("x_std", torch.ones(config.in_dim))
        self.register_buffer("y_mean", torch.zeros(config.out_dim))
        self.register_buffer("y_std", torch.ones(config.out_dim))
        self._act = ACTIVATIONS[config.activation]

    @property
    def ensemble_size(self) -> int:
        return self.config.ensemble_size

    # -- evaluation ----------------------------------------------------------------------
    def _forward_normalised(
        self, xn: torch.Tensor, with_logvar: bool = True
    ) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """Normalised mean and bounded log-variance (None unless ``with_logvar``), (E, N, out),
        for xn (E, N, in) or (N, in)."""
        out = self.config.out_dim
        last = len(self.weights) - 1
        # Up to BATCHED_ROWS rows per member (a fit's batches, the fast planner's 100 rows) all
        # members run in one batched matmul per layer, (E, N, in) x (E, in, out) + (E, 1, out):
        # fewer calls, 1.7x faster at a fit's batch of 32 and about 10% at 100 rows; above it one
        # matmul per member (batched was 10% slower at the thesis planner's 800 rows). The two
        # agree to float rounding (tested), and planned the same actions bit for bit here.
        grad = torch.is_grad_enabled()
        batched = grad or xn.shape[-2] <= self.BATCHED_ROWS
        members = [None] if batched else range(self.ensemble_size)
        means, logvars = [], []
        for e in members:
            h = xn if batched or xn.dim() == 2 else xn[e]
            for i, (W, b) in enumerate(zip(self.weights, self.biases)):
                if i == last and not with_logvar:  # the mean rows of the head only
                    W, b = W[:, :out], b[:, :out]
                if not batched:
                    h = F.linear(h, W[e], b[e])
                elif h.dim() == 3:
                    h = torch.baddbmm(b.unsqueeze(1), h, W.transpose(1, 2))
                else:  # a shared input (N, in) broadcasts over the members
                    h = torch.matmul(h, W.transpose(1, 2)) + b.unsqueeze(1)
                if i < last:
                    # in place when no gradient is recorded (planning): saves an allocation per layer
                    h = self._act(h, inplace=not grad)
            means.append(h[..., :out])
            if with_logvar:
                logvar = self.max_logvar - F.softplus(self.max_logvar - h[..., out:])
                logvars.append(self.min_logvar + F.softplus(logvar - self.min_logvar))
        if batched:
            return means[0], (logvars[0] if with_logvar else None)
        return torch.stack(means), (torch.stack(logvars) if with_logvar else None)

    def predict(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Per-member predictive mean and variance in target units, each (E, N, out).

        Args:
            x: inputs (N, in) shared by all members, or (E, N, in) one batch per member.
        """
        self._check_input(x)
        mean_n, logvar_n = self._forward_normalised((x - self.x_mean) / self.x_std)
        return mean_n * self.y_std + self.y_mean, logvar_n.exp() * self.y_std**2

    def predict_mean(self, x: torch.Tensor) -> torch.Tensor:
        """Per-member predictive mean in target units, (E, N, out); skips the variance head."""
        self._check_input(x)
        mean_n, _ = self._forward_normalised((x - self.x_mean) / self.x_std, with_logvar=False)
        return mean_n * self.y_std + self.y_mean

    def sample(self, x: torch.Tensor, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """One draw from each member's Gaussian (aleatoric noise included), (E, N, out)."""
        mean, var = self.predict(x)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return mean + var.sqrt() * noise

    def _check_input(self, x: torch.Tensor) -> None:
        shape = tuple(x.shape)
        ok = ((len(shape) == 2 or (len(shape) == 3 and shape[0] == self.ensemble_size))
              and shape[-1] == self.config.in_dim)
        if not ok:
            raise ValueError(
                f"PENN input must be (N, {self.config.in_dim}) or ({self.ensemble_size}, N, {self.config.in_dim}), "
                f"got {shape}"
            )

    # -- training ------------------------------------------------------------------------
    def fit(self, x: np.ndarray, y: np.ndarray, config: Optional[FitConfig] = None, seed: int = 0) -> Dict[str, Any]:
        """Fit normalisers and weights to (x, y) by Gaussian NLL with bootstrap and early stopping.

        Each member keeps the weights of its own best holdout epoch.

        Args:
            x: inputs (N, in).
            y: targets (N, out).
            config: training options.
            seed: seed of the split, bootstrap resampling and batch order.

        Returns:
            ``{"epochs": ..., "train_nll": ..., "holdout_mse": ...}`` (normalised units).
        """
        cfg = config or FitConfig()
        x = torch.as_tensor(np.asarray(x), dtype=torch.float32)
        y = torch.as_tensor(np.asarray(y), dtype=torch.float32)
        if x.dim() != 2 or y.dim() != 2 or x.shape[0] != y.shape[0] or x.shape[1] != self.config.in_dim \
                or y.shape[1] != self.config.out_dim:
            raise ValueError(
                f"fit needs x (N, {self.config.in_dim}) and y (N, {self.config.out_dim}), "
                f"got {tuple(x.shape)} and {tuple(y.shape)}"
            )
        if not (torch.isfinite(x).all() and torch.isfinite(y).all()):
            raise ValueError("fit data contain NaN or inf")
        gen = torch.Generator().manual_seed(int(seed))
        n = x.shape[0]
        order = torch.randperm(n, generator=gen)
        n_hold = int(round(cfg.holdout * n)) if n >= 10 else 0
        hold, train = order[:n_hold], order[n_hold:]
        self._fit_normalisers(x[train], y[train])
        xn, yn = (x - self.x_mean) / self.x_std, (y - self.y_mean) / self.y_std
        E = self.ensemble_size
        boot = train[torch.randint(len(train), (E, len(train)), generator=gen)]
        params = [p for name, p in self.named_parameters() if name not in ("max_logvar", "min_logvar")]
        optim = torch.optim.Adam(
            [{"params": params, "weight_decay": cfg.weight_decay},
             {"params": [self.max_logvar, self.min_logvar], "weight_decay": 0.0}],
            lr=cfg.lr, **self.ADAM_OPTIONS,
        )
        best = torch.full((E,), float("inf"))
        best_state = {k: v.detach().clone() for k, v in self.state_dict().items()}
        stale, epoch, train_nll = 0, 0, float("nan")
        for epoch in range(1, cfg.max_epochs + 1):
            perm = torch.stack([boot[e, torch.randperm(boot.shape[1], generator=gen)] for e in range(E)])
            total, batches = 0.0, 0
            for start in range(0, perm.shape[1], cfg.batch_size):
                idx = perm[:, start:start + cfg.batch_size]
                mean, logvar = self._forward_normalised(xn[idx])
                nll = (((mean - yn[idx]) ** 2) * torch.exp(-logvar) + logvar).mean(dim=(1, 2)).sum()
                loss = nll + cfg.logvar_reg * (self.max_logvar.sum() - self.min_logvar.sum())
                optim.zero_grad()
                loss.backward()
                optim.step()
                total += float(nll.detach()) / E
                batches += 1
            train_nll = total / max(batches, 1)
            if n_hold == 0:
                continue
            with torch.no_grad():
                mean, _ = self._forward_normalised(xn[hold], with_logvar=False)
                mse = ((mean - yn[hold]) ** 2).mean(dim=(1, 2))
            improved = mse < best * (1.0 - 1e-4)
            if improved.any():
                stale = 0
                state = self.state_dict()
                for e in torch.nonzero(improved).flatten().tolist():
                    for k in self._member_keys():
                        best_state[k][e] = state[k][e]
                best = torch.where(improved, mse, best)
            else:
                stale += 1
                if stale >= cfg.patience:
                    break
        if n_hold:
            state = self.state_dict()
            for k in self._member_keys():
                state[k].copy_(best_state[k])
        return {"epochs": epoch, "train_nll": train_nll, "holdout_mse": float(best.mean()) if n_hold else float("nan")}

    def _member_keys(self) -> Sequence[str]:
        return [k for k in self.state_dict() if k.startswith(("weights.", "biases."))]

    def _fit_normalisers(self, x: torch.Tensor, y: torch.Tensor) -> None:
        def stats(t: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
            std = t.std(dim=0, unbiased=False) if t.shape[0] > 1 else torch.ones(t.shape[1])
            return t.mean(dim=0), torch.where(std > 1e-6, std, torch.ones_like(std))

        self.x_mean, self.x_std = stats(x)
        self.y_mean, self.y_std = stats(y)

    # -- persistence ---------------------------------------------------------------------
    def to_arrays(self, prefix: str = "") -> Dict[str, np.ndarray]:
        """The architecture (a JSON entry) and every tensor, as numpy arrays named ``prefix + key``."""
        arrays = {prefix + k: v.detach().cpu().numpy().copy() for k, v in self.state_dict().items()}
        arrays[prefix + _META_KEY] = np.array(json.dumps(asdict(self.config)))
        return arrays

    @classmethod
    def from_arrays(
        cls,
        arrays: Mapping[str, np.ndarray],
        prefix: str = "",
        in_dim: Optional[int] = None,
        out_dim: Optional[int] = None,
    ) -> "PENN":
        """Rebuild a PENN from :meth:`to_arrays`; refuse one of other dimensions.

        Raises:
            ValueError: if the arrays are incomplete, or ``in_dim`` / ``out_dim``
                are given and differ from the saved ones.
        """
        meta_key = prefix + _META_KEY
        if meta_key not in arrays:
            raise ValueError(f"no PENN architecture entry {meta_key!r} (not a PENN model?)")
        config = PENNConfig(**json.loads(str(arrays[meta_key])))
        expected = (in_dim or config.in_dim, out_dim or config.out_dim)
        if (config.in_dim, config.out_dim) != expected:
            raise ValueError(
                f"saved PENN maps {config.in_dim} inputs to {config.out_dim} outputs, "
                f"but {expected[0]} inputs and {expected[1]} outputs are needed here"
            )
        model = cls(config)
        state = model.state_dict()
        saved = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix) and k != meta_key}
        if set(saved) != set(state):
            raise ValueError(f"PENN arrays {sorted(saved)} do not match the architecture's {sorted(state)}")
        for k, v in saved.items():
            if tuple(v.shape) != tuple(state[k].shape):
                raise ValueError(f"PENN array {k!r} has shape {tuple(v.shape)}, expected {tuple(state[k].shape)}")
        model.load_state_dict({k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in saved.items()})
        return model

    def save(self, path: PathLike) -> None:
        """Write the model to ``path`` (an ``.npz`` archive, no pickle)."""
        with open(path, "wb") as fh:
            np.savez(fh, **self.to_arrays())

    @classmethod
    def load(cls, path: PathLike, in_dim: Optional[int] = None, out_dim: Optional[int] = None) -> "PENN":
        """Read a model written by :meth:`save`; with ``in_dim`` / ``out_dim``, refuse other dimensions."""
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}
        try:
            return cls.from_arrays(arrays, in_dim=in_dim, out_dim=out_dim)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc

