"""PENN fit time per transition against the per-member implementation, in one process.

The reference is the fit as it was before the members were batched: one ``F.linear`` per
member and layer, and torch's default one-tensor-at-a-time Adam on CPU. Ours runs every
member in one batched matmul per layer and the multi-tensor Adam. The forward pass (the
planner's) gives the same numbers bit for bit; the fit's gradients differ in float rounding
only. Both fit the same data (the impedance toy's transition shape, 12 -> 6, 3 x 256, 5
members) for the same epochs, alternating, best of ``--repeats``; printed per batch size
(MPVIC fits with 32, PETS with 256): ms per transition and epoch, and the ratio (target: the
time halved, ratio >= 2).

    python benchmarks/penn_fit_speed.py [--transitions 2000] [--epochs 3] [--repeats 3]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F

from vilc_tasks.agents.penn import PENN, FitConfig, PENNConfig


class PerMemberPENN(PENN):
    """The reference: one matmul per member and layer, one-tensor-at-a-time Adam."""

    ADAM_OPTIONS = {"foreach": False}

    def _forward_normalised(self, xn, with_logvar=True):
        out = self.config.out_dim
        means, logvars = [], []
        last = len(self.weights) - 1
        for e in range(self.ensemble_size):
            h = xn[e] if xn.dim() == 3 else xn
            for i, (W, b) in enumerate(zip(self.weights, self.biases)):
                if i < last:
                    h = self._act(F.linear(h, W[e], b[e]), inplace=not torch.is_grad_enabled())
                elif with_logvar:
                    h = F.linear(h, W[e], b[e])
                else:
                    h = F.linear(h, W[e, :out], b[e, :out])
            means.append(h[..., :out])
            if with_logvar:
                logvar = self.max_logvar - F.softplus(self.max_logvar - h[..., out:])
                logvars.append(self.min_logvar + F.softplus(logvar - self.min_logvar))
        return torch.stack(means), (torch.stack(logvars) if with_logvar else None)


def fit_time(cls: type, x: np.ndarray, y: np.ndarray, batch: int, epochs: int) -> float:
    model = cls(PENNConfig(x.shape[1], y.shape[1]), seed=0)
    t0 = time.perf_counter()
    model.fit(x, y, FitConfig(max_epochs=epochs, batch_size=batch, patience=epochs + 1), seed=0)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--transitions", type=int, default=2000)
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--batch", type=int, nargs="+", default=[32, 256])
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(args.transitions, 12)).astype(np.float32)
    y = (0.5 * x[:, :6] + 0.1 * rng.normal(size=(args.transitions, 6))).astype(np.float32)
    fit_time(PENN, x[:100], y[:100], 32, 1)  # warm-up: torch's lazy imports on the first step
    rows = args.transitions * (1 - FitConfig().holdout) * args.epochs
    print(f"torch threads {args.threads}; {args.transitions} transitions, {args.epochs} epochs, best of {args.repeats}")
    print(f"{'batch':>6}{'per-member ms/transition':>27}{'batched ms/transition':>24}{'ratio':>8}")
    for batch in args.batch:
        best = {PerMemberPENN: np.inf, PENN: np.inf}
        for rep in range(args.repeats):
            for cls in (PerMemberPENN, PENN) if rep % 2 == 0 else (PENN, PerMemberPENN):
                best[cls] = min(best[cls], fit_time(cls, x, y, batch, args.epochs))
        ref, ours = best[PerMemberPENN] / rows * 1e3, best[PENN] / rows * 1e3
        print(f"{batch:>6}{ref:>27.3f}{ours:>24.3f}{ref / ours:>8.2f}")


if __name__ == "__main__":
    main()
