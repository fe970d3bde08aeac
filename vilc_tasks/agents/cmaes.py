"""CMA-ES over a batched objective: BIPOP restarts and UH noise handling from the ``cma`` package.

The objective scores a whole population in one call,

    objective(X: ndarray (m, dim)) -> ndarray (m,)      (lower is better),

so a model-based policy search can roll out every candidate in one batched
tensor computation. :class:`CMAES` runs the ask / tell loop of
``cma.CMAEvolutionStrategy`` with

- **BIPOP restarts** (Hansen 2009): after the first run, each restart is either
  a "large" run (population doubled, initial step size ``sigma0``) or a "small"
  run (population between the default and the current large one, step size
  ``sigma0 * 10**(-2 u)``, u ~ U(0, 1)), choosing the regime that has used
  fewer evaluations so far (the first run counts as large);
- **UH noise handling** (Hansen et al. 2009) through ``cma.NoiseHandler``: a few
  candidates are re-evaluated (slightly perturbed) each generation, the rank
  changes measure the noise, and when noise dominates the step size is raised
  and each fitness becomes the median of more evaluations. The re-evaluations
  are batched too: one population call plus one re-evaluation call per
  generation.

Everything random comes from ``seed``: cma samples from numpy's global RNG,
which is seeded per run and restored to its previous state afterwards.
Finally the mean of every run is re-evaluated ``final_evals`` times (one call)
and the best mean is returned: under noise the mean is a better estimate of
the optimum than the best single sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

import cma
import numpy as np

from vilc_tasks.checks import build_config

__all__ = ["BatchObjective", "CMAConfig", "CMAES", "CMAResult", "RunInfo"]

BatchObjective = Callable[[np.ndarray], np.ndarray]

# Options the wrapper sets itself; passing them through ``cma_options`` would be ambiguous.
_OWN_CMA_OPTIONS = ("popsize", "seed", "bounds", "maxiter", "maxfevals", "verbose", "verb_disp", "verb_log")


@dataclass
class CMAConfig:
    """Options of :class:`CMAES`.

    Attributes:
        sigma0: initial step size (units of the search variables).
        popsize: population of the first run; ``None`` = cma's default 4 + 3 ln(dim).
        restarts: number of restarts with a larger population after the first run
            (BIPOP small-population runs come on top, as in cma's ``fmin2``).
        bipop: interleave small-population restarts (BIPOP); else plain IPOP.
        noise_handling: UH-CMA-ES noise handling (``cma.NoiseHandler``).
        max_reevals: with noise handling, the most evaluations aggregated (median)
            into one fitness value.
        max_evals: budget of objective evaluations (rows scored) over all runs, a
            generation may overshoot it and the final choice's ``final_evals``
            per run come on top; ``None`` = no budget, the runs stop on cma's
            own criteria.
        max_iter: generations per run; ``None`` = cma's default.
        bounds: ``None`` or ``(lower, upper)`` box for every variable.
        final_evals: evaluations of each run's final mean when choosing the result.
        seed: seed of all randomness (sampling, BIPOP draws, re-evaluation choice).
        batched: score each population with one objective call; ``False`` calls
            the objective once per candidate (same result; for checking objectives).
        cma_options: further ``cma.CMAOptions`` (e.g. ``{"CMA_diagonal": True}``).
    """

    sigma0: float = 0.5
    popsize: Optional[int] = None
    restarts: int = 2
    bipop: bool = True
    noise_handling: bool = True
    max_reevals: int = 5
    max_evals: Optional[int] = None
    max_iter: Optional[int] = None
    bounds: Optional[Tuple[float, float]] = None
    final_evals: int = 5
    seed: int = 0
    batched: bool = True
    cma_options: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.sigma0, (int, float)) and math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"sigma0 must be a positive step size, got {self.sigma0!r}")
        for name, minimum, optional in (("popsize", 2, True), ("restarts", 0, False), ("max_reevals", 1, False),
                                        ("max_evals", 1, True), ("max_iter", 1, True), ("final_evals", 1, False)):
            value = getattr(self, name)
            if value is None and optional:
                continue
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
                raise ValueError(f"{name} must be an int >= {minimum}{' or None' if optional else ''}, got {value!r}")
        if self.bounds is not None:
            try:
                lo, hi = (float(b) for b in self.bounds)
            except (TypeError, ValueError):
                raise ValueError(f"bounds must be None or a pair (lower, upper), got {self.bounds!r}") from None
            if not lo < hi:
                raise ValueError(f"bounds must satisfy lower < upper, got {self.bounds!r}")
            self.bounds = (lo, hi)
        if not isinstance(self.seed, int):
            raise ValueError(f"seed must be an int, got {self.seed!r}")
        valid = set(cma.CMAOptions())
        unknown = sorted(set(self.cma_options) - valid)
        own = sorted(set(self.cma_options) & set(_OWN_CMA_OPTIONS))
        if unknown:
            raise ValueError(f"cma_options: unknown cma option(s) {unknown}; see cma.CMAOptions() for the valid ones")
        if own:
            raise ValueError(f"cma_options: {own} are set through CMAConfig fields, not cma_options")
        self.cma_options = dict(self.cma_options)


@dataclass(frozen=True)
class RunInfo:
    """One CMA-ES run of the restart sequence."""

    kind: str  # "first", "large" or "small"
    popsize: int
    sigma0: float
    generations: int
    evaluations: int
    best_f: float  # best single evaluation seen in the run
    stop: Tuple[str, ...]  # cma's termination criteria that fired


@dataclass(frozen=True)
class CMAResult:
    """Outcome of :meth:`CMAES.minimize`.

    Attributes:
        x: chosen solution (dim,): the best of the runs' final means.
        f: median of its ``final_evals`` re-evaluations.
        evaluations: objective evaluations (rows) used, the final choice included.
        generations: generations over all runs.
        calls: objective calls.
        runs: per-run summary, in order.
    """

    x: np.ndarray
    f: float
    evaluations: int
    generations: int
    calls: int
    runs: Tuple[RunInfo, ...]


class CMAES:
    """BIPOP-CMA-ES with UH noise handling over a batched objective; see the module doc.

    Construction: ``CMAES(config)`` or ``CMAES(**options)`` with :class:`CMAConfig`'s
    fields; unknown options raise ``ValueError`` naming the valid ones.
    """

    def __init__(self, config: Optional[CMAConfig] = None, **options: Any) -> None:
        config = build_config("CMAES", CMAConfig, config, options)
        self.config = config

    def minimize(self, objective: BatchObjective, x0: np.ndarray) -> CMAResult:
        """Minimise ``objective`` from ``x0`` (dim,), dim >= 2.

        Raises:
            ValueError: for a bad ``x0`` or an objective that returns the wrong shape
                or non-finite values.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim != 1 or x0.size < 2 or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite vector of length >= 2, got shape {x0.shape}")
        saved_state = np.random.get_state()
        try:
            return _Search(self.config, objective, x0).run()
        finally:
            np.random.set_state(saved_state)


class _Search:
    """State of one :meth:`CMAES.minimize` call."""

    def __init__(self, config: CMAConfig, objective: BatchObjective, x0: np.ndarray) -> None:
        self.cfg, self.objective, self.x0 = config, objective, x0
        self.rng = np.random.default_rng(config.seed)
        self.evaluations = self.calls = 0

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """Score the rows of X (m, dim), batched or one by one."""
        X = np.asarray(X, dtype=float)
        if self.cfg.batched:
            f = np.asarray(self.objective(X), dtype=float)
            self.calls += 1
        else:
            f = np.concatenate([np.ravel(np.asarray(self.objective(x[None]), dtype=float)) for x in X])
            self.calls += len(X)
        if f.shape != (len(X),):
            raise ValueError(f"objective must return shape ({len(X)},) for input {X.shape}, got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError(f"objective returned {int(np.sum(~np.isfinite(f)))} non-finite values of {len(f)}")
        self.evaluations += len(X)
        return f

    def evaluate_median(self, X: np.ndarray, repeats: int) -> np.ndarray:
        """Median over ``repeats`` evaluations of each row of X, all in one call."""
        f = self.evaluate(np.repeat(X, repeats, axis=0))
        return np.median(f.reshape(len(X), repeats), axis=1)

    def budget_left(self) -> float:
        return math.inf if self.cfg.max_evals is None else self.cfg.max_evals - self.evaluations

    def run(self) -> CMAResult:
        cfg = self.cfg
        runs: List[RunInfo] = []
        means: List[np.ndarray] = []
        popsize0 = cfg.popsize or int(4 + 3 * math.log(self.x0.size))
        large_evals = small_evals = 0
        n_large = 0
        while True:
            if not runs:
                kind, popsize, sigma, max_iter = "first", popsize0, cfg.sigma0, cfg.max_iter
            elif cfg.bipop and small_evals < large_evals:
                u = self.rng.uniform()
                kind = "small"
                popsize = max(2, int(popsize0 * (2.0**n_large) ** (self.rng.uniform() ** 2)))
                sigma = cfg.sigma0 * 10.0 ** (-2.0 * u)
                max_iter = max(1, int(0.5 * large_evals / popsize))
                if cfg.max_iter is not None:
                    max_iter = min(max_iter, cfg.max_iter)
            else:
                n_large += 1
                kind, popsize, sigma, max_iter = "large", popsize0 * 2**n_large, cfg.sigma0, cfg.max_iter
            info, mean = self.run_once(kind, popsize, sigma, max_iter)
            runs.append(info)
            means.append(mean)
            if kind == "small":
                small_evals += info.evaluations
            else:
                large_evals += info.evaluations
            # As in cma.fmin2, the sequence ends after the last allowed large run.
            if (kind != "small" and n_large >= cfg.restarts) or self.budget_left() < 2 * popsize0:
                break
        candidates = np.stack(means)
        f_final = self.evaluate_median(candidates, cfg.final_evals)
        best = int(np.argmin(f_final))
        return CMAResult(
            x=candidates[best].copy(),
            f=float(f_final[best]),
            evaluations=self.evaluations,
            generations=sum(r.generations for r in runs),
            calls=self.calls,
            runs=tuple(runs),
        )

    def run_once(self, kind: str, popsize: int, sigma: float,
                 max_iter: Optional[int]) -> Tuple[RunInfo, np.ndarray]:
        """One CMA-ES run of the restart sequence; returns its summary and final mean."""
        cfg = self.cfg
        opts: Dict[str, Any] = {
            **cfg.cma_options,
            "popsize": popsize,
            # cma reads seed 0 as "seed from the clock": keep it positive.
            "seed": int(self.rng.integers(1, 2**31 - 1)),
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
        }
        if cfg.bounds is not None:
            opts["bounds"] = list(cfg.bounds)
        if max_iter is not None:
            opts["maxiter"] = max_iter
        if cfg.noise_handling:
            # As in cma.fmin2: under noise a growing step size is expected, not a divergence.
            opts["tolfacupx"] = math.inf
        if cfg.max_evals is not None:
            opts["maxfevals"] = max(1, int(self.budget_left()))
        es = cma.CMAEvolutionStrategy(self.x0, sigma, opts)
        handler = cma.NoiseHandler(es.N, maxevals=[1, 1, cfg.max_reevals]) if cfg.noise_handling else None
        start_evals, generations = self.evaluations, 0
        best_f = math.inf
        while not es.stop() and self.budget_left() > 0:
            X = np.asarray(es.ask())
            repeats = int(handler.evaluations) if handler is not None else 1
            fit = self.evaluate_median(X, repeats)
            es.tell(list(X), fit.tolist())
            es.countevals += (repeats - 1) * len(X)
            best_f = min(best_f, float(fit.min()))
            if handler is not None:
                es.sigma *= self.uncertainty_step(es, handler, X, fit, repeats)
            generations += 1
        used = self.evaluations - start_evals
        stop = tuple(sorted(str(k) for k in es.stop(check=False))) or ("budget",)
        info = RunInfo(kind, popsize, float(sigma), generations, used, best_f, stop)
        return info, np.asarray(es.result.xfavorite, dtype=float)

    def uncertainty_step(self, es: cma.CMAEvolutionStrategy, handler: cma.NoiseHandler,
                         X: np.ndarray, fit: np.ndarray, repeats: int) -> float:
        """UH measurement with the re-evaluations in one batched call; returns the sigma factor.

        ``NoiseHandler.reeval`` would call the objective once per re-evaluated
        candidate; this does the same re-evaluation (perturbed copies, median of
        ``repeats``) in one call and hands the result to cma's measurement and
        treatment (``update_measure``, ``treat``).
        """
        idx = handler.indices(fit.tolist())
        if len(idx) == 0:
            return 1.0
        perturbed = np.stack([np.asarray(es.ask(1, X[i], handler.epsilon)[0]) for i in idx])
        refit = self.evaluate_median(perturbed, repeats)
        handler.fit = fit.tolist()
        handler.fitre = fit.tolist()
        for i, f in zip(idx, refit):
            handler.fitre[i] = float(f)
        handler.idx = idx
        handler.evaluations_just_done = repeats * len(idx)
        es.countevals += handler.evaluations_just_done
        handler.update_measure()
        return float(handler.treat())
