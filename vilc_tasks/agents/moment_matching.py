"""Analytic moment matching of Gaussian distributions through GPs and policies (PILCO).

Deisenroth's derivation (PILCO; thesis ch. 9): a Gaussian input x ~ N(m, S)
is pushed through

- a GP with an ARD squared-exponential kernel and E independent outputs
  (:func:`gp_moments`): exact predictive mean, full output covariance (the
  E x E cross terms between outputs plus the model's own variance) and the
  input-output covariance Cov[x, f(x)];
- an RBF network, the GP-mean-like form without model variance
  (:func:`rbf_policy_moments`), or a linear map (:func:`linear_policy_moments`);
- the sine squashing u = u_max sin(u~) (:func:`sin_squash_moments`), whose
  moments are exact for a Gaussian u~;
- the saturating cost c = 1 - exp(-||F - F_d||^2 / sigma_c^2)
  (:func:`expected_saturating_cost`, exact for a Gaussian F).

:func:`propagate` chains policy and GP into one time step: it joins state and
action into one Gaussian (with their cross-covariance) and returns the next
state as x + delta. Where a chain passes a non-Gaussian intermediate (the RBF
output before the squashing, the state-action pair after an RBF policy), the
intermediate is replaced by the Gaussian with its exact moments, as in PILCO.

Every function is pure, batched over leading dimensions of ``m`` / ``S``,
differentiable with autograd, and uses Cholesky factorisations only
(PLATFORM.md: batched LU inverses are unreliable on the target machines).
Work in float64: the exponentials of Mahalanobis terms lose float32 precision.

Shapes: m (..., D), S (..., D, D); outputs mean (..., E), cov (..., E, E),
cross-covariance Cov[x, y] (..., D, E). Units are those of the inputs and
outputs (the GP quantities are in raw data units).
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Optional, Tuple

import torch
from torch import Tensor

__all__ = [
    "GPTensors",
    "Moments",
    "PolicyMoments",
    "expected_saturating_cost",
    "gp_moments",
    "joint_state_action",
    "linear_policy_moments",
    "propagate",
    "propagate_joint",
    "rbf_policy_moments",
    "sin_squash_moments",
    "squashed",
]


class Moments(NamedTuple):
    """Mean (..., E), covariance (..., E, E) and input-output covariance Cov[x, y] (..., D, E)."""

    mean: Tensor
    cov: Tensor
    cross: Tensor


class GPTensors(NamedTuple):
    """The fitted quantities of an exact GP with E outputs, raw data units.

    Attributes:
        X_train: (n, D) training inputs.
        beta: (E, n) = (K + noise_var I)^-1 (Y - y_mean).
        chol: (E, n, n) lower Cholesky factor of K + noise_var I.
        lengthscales: (E, D) ARD lengthscales.
        signal_var: (E,) kernel signal variance.
        noise_var: (E,) observation noise variance.
        y_mean: (E,) constant prior mean.
        K_inv: (E, n, n) = (K + noise_var I)^-1, optional: saves recomputing it from
            ``chol`` at every step of a rollout.
    """

    X_train: Tensor
    beta: Tensor
    chol: Tensor
    lengthscales: Tensor
    signal_var: Tensor
    noise_var: Tensor
    y_mean: Tensor
    K_inv: Optional[Tensor] = None

    @classmethod
    def from_gp(cls, gp: object) -> "GPTensors":
        """Collect the tensors of a fitted :class:`vilc_tasks.agents.gp.ExactGP`."""
        return cls(*(getattr(gp, name, None) for name in cls._fields))

    def moments(self, m: Tensor, S: Tensor, include_noise: bool = False) -> Moments:
        """:func:`gp_moments` of N(m, S) through this GP."""
        return gp_moments(m, S, self.X_train, self.beta, self.lengthscales, self.signal_var,
                          chol=self.chol, noise_var=self.noise_var, y_mean=self.y_mean,
                          include_noise=include_noise, K_inv=self.K_inv)


# A policy's moment map: (m (..., D), S (..., D, D)) -> moments of the action.
PolicyMoments = Callable[[Tensor, Tensor], Moments]


def _symmetric(A: Tensor) -> Tensor:
    return 0.5 * (A + A.transpose(-1, -2))


def _eye_like(S: Tensor, size: int) -> Tensor:
    return torch.eye(size, dtype=S.dtype, device=S.device)


def gp_moments(
    m: Tensor,
    S: Tensor,
    X_train: Tensor,
    beta: Tensor,
    lengthscales: Tensor,
    signal_var: Tensor,
    chol: Optional[Tensor] = None,
    noise_var: Optional[Tensor] = None,
    y_mean: Optional[Tensor] = None,
    include_noise: bool = False,
    K_inv: Optional[Tensor] = None,
) -> Moments:
    """Exact moments of f(x), x ~ N(m, S), for a GP f with ARD SE kernel and E outputs.

    With k_e(a, b) = signal_var[e] exp(-0.5 sum_d ((a_d - b_d) / l[e, d])^2) and
    the posterior mean h_e(x) = y_mean[e] + sum_i beta[e, i] k_e(x, X_i):

    - mean_e = E[h_e(x)];
    - cov_ab = Cov[h_a, h_b] + delta_ab E[var_a(x)] (+ delta_ab noise_var[a] with
      ``include_noise``); the expected model variance needs ``chol``;
    - cross = Cov[x, h(x)].

    Without ``chol`` the function is a deterministic RBF expansion (no model
    variance): the form of an RBF-network policy.

    Args:
        m: (..., D) input mean.
        S: (..., D, D) input covariance (positive semi-definite).
        X_train: (n, D) training inputs / basis centres.
        beta: (E, n) weights.
        lengthscales: (E, D) lengthscales, input units.
        signal_var: (E,) signal variances.
        chol: (E, n, n) lower Cholesky factor of K + noise_var I, or None.
        noise_var: (E,) noise variances (needed with ``include_noise``).
        y_mean: (E,) constant mean, or None for zero.
        include_noise: add the observation noise to the output covariance.
        K_inv: (E, n, n) precomputed ``cholesky_inverse(chol)``, or None to compute it.

    Returns:
        :class:`Moments` (mean (..., E), cov (..., E, E), cross (..., D, E)).
    """
    E, n = beta.shape
    D = X_train.shape[-1]
    if m.shape[-1] != D or S.shape[-2:] != (D, D) or lengthscales.shape != (E, D):
        raise ValueError(
            f"inconsistent shapes: m {tuple(m.shape)}, S {tuple(S.shape)}, X_train {tuple(X_train.shape)}, "
            f"lengthscales {tuple(lengthscales.shape)}, beta {tuple(beta.shape)}; expected m (..., D), "
            "S (..., D, D), lengthscales (E, D), beta (E, n)"
        )
    if include_noise and noise_var is None:
        raise ValueError("include_noise=True needs noise_var")
    lam = lengthscales * lengthscales  # (E, D)
    inv_lam = 1.0 / lam
    nu = X_train - m.unsqueeze(-2)  # (..., n, D)
    nu_e = nu.unsqueeze(-3)  # (..., 1, n, D)

    # Mean: q_ei = sf2_e |S/Lam_e + I|^-1/2 exp(-0.5 nu_i^T (S + Lam_e)^-1 nu_i).
    L_b = torch.linalg.cholesky(S.unsqueeze(-3) + torch.diag_embed(lam))  # (..., E, D, D)
    nu_t = nu_e.transpose(-1, -2).expand(*L_b.shape[:-1], n)  # (..., E, D, n)
    sol = torch.cholesky_solve(nu_t, L_b)  # (S + Lam_e)^-1 nu_i, (..., E, D, n)
    maha = (nu_t * sol).sum(-2)  # (..., E, n)
    logdet = 2.0 * torch.log(torch.diagonal(L_b, dim1=-2, dim2=-1)).sum(-1) - torch.log(lam).sum(-1)
    q = signal_var.unsqueeze(-1) * torch.exp(-0.5 * maha - 0.5 * logdet.unsqueeze(-1))
    qb = q * beta  # (..., E, n)
    mean0 = qb.sum(-1)  # (..., E) before the constant mean
    mean = mean0 if y_mean is None else mean0 + y_mean

    # Cross-covariance: Cov[x, h_e] = S (S + Lam_e)^-1 sum_i qb_ei nu_i.
    t = (sol * qb.unsqueeze(-2)).sum(-1)  # (..., E, D)
    cross = S @ t.transpose(-1, -2)  # (..., D, E)

    # Second moments: Q_ab,ij = k_a(X_i, m) k_b(X_j, m) |R|^-1/2 exp(0.5 z^T R^-1 S z),
    # R = S (Lam_a^-1 + Lam_b^-1) + I, z = Lam_a^-1 nu_i + Lam_b^-1 nu_j. With the
    # diagonal L = Lam_a^-1 + Lam_b^-1 and B = L^1/2 S L^1/2 + I (SPD),
    # R^-1 S = L^-1/2 (I - B^-1) L^-1/2 and |R| = |B|: Cholesky only, S may be singular.
    zeta = nu_e * inv_lam.unsqueeze(-2)  # (..., E, n, D)
    logk = torch.log(signal_var).unsqueeze(-1) - 0.5 * (nu_e * zeta).sum(-1)  # (..., E, n)
    L_sum = inv_lam.unsqueeze(1) + inv_lam.unsqueeze(0)  # (E, E, D)
    root = torch.sqrt(L_sum)
    S_ab = S.unsqueeze(-3).unsqueeze(-3)  # (..., 1, 1, D, D)
    B = root.unsqueeze(-1) * S_ab * root.unsqueeze(-2) + _eye_like(S, D)
    L_c = torch.linalg.cholesky(B)  # (..., E, E, D, D)
    logdet_r = 2.0 * torch.log(torch.diagonal(L_c, dim1=-2, dim2=-1)).sum(-1)  # (..., E, E)
    T = (_eye_like(S, D) - torch.cholesky_inverse(L_c)) / (root.unsqueeze(-1) * root.unsqueeze(-2))
    Tz_a = torch.einsum("...and,...abde->...abne", zeta, T)  # (..., E, E, n, D)
    quad_a = (Tz_a * zeta.unsqueeze(-3)).sum(-1)  # zeta_a^T T zeta_a, (..., E, E, n)
    quad_b = torch.einsum("...bnd,...abde,...bne->...abn", zeta, T, zeta)
    quad_ab = torch.einsum("...abie,...bje->...abij", Tz_a, zeta)
    log_q = (
        logk.unsqueeze(-2).unsqueeze(-1)  # log k_a(X_i), (..., E, 1, n, 1)
        + logk.unsqueeze(-3).unsqueeze(-2)  # log k_b(X_j), (..., 1, E, 1, n)
        + 0.5 * (quad_a.unsqueeze(-1) + quad_b.unsqueeze(-2) + 2.0 * quad_ab)
        - 0.5 * logdet_r.unsqueeze(-1).unsqueeze(-1)
    )
    Q = torch.exp(log_q)  # (..., E, E, n, n)
    second = torch.einsum("ai,...abij,bj->...ab", beta, Q, beta)
    cov = second - mean0.unsqueeze(-1) * mean0.unsqueeze(-2)
    if chol is not None:
        iK = torch.cholesky_inverse(chol) if K_inv is None else K_inv  # (E, n, n)
        Q_aa = torch.diagonal(Q, dim1=-4, dim2=-3).movedim(-1, -3)  # (..., E, n, n)
        model_var = signal_var - (iK * Q_aa).sum((-2, -1))
        cov = cov + torch.diag_embed(model_var)
    if include_noise:
        cov = cov + torch.diag_embed(noise_var.expand(mean.shape))
    return Moments(mean, _symmetric(cov), cross)


def rbf_policy_moments(m: Tensor, S: Tensor, centres: Tensor, weights: Tensor, lengthscales: Tensor) -> Moments:
    """Moments of the RBF network u~_f(x) = sum_i w_fi exp(-0.5 |(x - c_i) / l_f|^2), x ~ N(m, S).

    Args:
        m, S: (..., D), (..., D, D) input distribution.
        centres: (M, D) basis-function centres.
        weights: (F, M) output weights.
        lengthscales: (F, D) or (D,) basis widths (shared by all outputs if (D,)).

    Returns:
        :class:`Moments` of the (unsquashed) network output, F outputs.
    """
    F_out = weights.shape[0]
    ls = lengthscales.expand(F_out, centres.shape[-1])
    return gp_moments(m, S, centres, weights, ls, torch.ones(F_out, dtype=weights.dtype))


def linear_policy_moments(m: Tensor, S: Tensor, W: Tensor, b: Tensor) -> Moments:
    """Exact moments of u~ = W x + b, x ~ N(m, S); W (F, D), b (F,)."""
    return Moments(m @ W.T + b, _symmetric(W @ S @ W.T), S @ W.T)


def sin_squash_moments(m: Tensor, S: Tensor, u_max: Tensor) -> Moments:
    """Exact moments of u = u_max sin(u~), u~ ~ N(m, S) (F-dimensional).

    E[sin a] = exp(-S_aa / 2) sin m_a and
    E[sin a sin b] = 0.5 (exp(-(S_aa + S_bb - 2 S_ab) / 2) cos(m_a - m_b)
                          - exp(-(S_aa + S_bb + 2 S_ab) / 2) cos(m_a + m_b));
    Cov[u~, u_b] = S[:, b] u_max_b exp(-S_bb / 2) cos m_b (Stein's lemma).

    Args:
        m: (..., F) mean of u~ (rad).
        S: (..., F, F) covariance of u~.
        u_max: (F,) amplitudes (action units).

    Returns:
        :class:`Moments` with cross = Cov[u~, u] (..., F, F).
    """
    var = torch.diagonal(S, dim1=-2, dim2=-1)
    decay = torch.exp(-0.5 * var)
    mean = u_max * decay * torch.sin(m)
    v_sum = var.unsqueeze(-1) + var.unsqueeze(-2)
    e_minus = torch.exp(-0.5 * (v_sum - 2.0 * S)) * torch.cos(m.unsqueeze(-1) - m.unsqueeze(-2))
    e_plus = torch.exp(-0.5 * (v_sum + 2.0 * S)) * torch.cos(m.unsqueeze(-1) + m.unsqueeze(-2))
    amp = u_max.unsqueeze(-1) * u_max.unsqueeze(-2)
    cov = amp * 0.5 * (e_minus - e_plus) - mean.unsqueeze(-1) * mean.unsqueeze(-2)
    cross = S * (u_max * decay * torch.cos(m)).unsqueeze(-2)
    return Moments(mean, _symmetric(cov), cross)


def squashed(policy: PolicyMoments, u_max: Tensor) -> PolicyMoments:
    """The moment map of ``u_max sin(policy(x))``.

    Cov[x, u] = Cov[x, u~] diag(u_max exp(-S~_ff / 2) cos m~_f), exact when x and
    u~ are jointly Gaussian (linear policy) and PILCO's approximation otherwise.
    """

    def moments(m: Tensor, S: Tensor) -> Moments:
        inner = policy(m, S)
        var = torch.diagonal(inner.cov, dim1=-2, dim2=-1)
        gain = u_max * torch.exp(-0.5 * var) * torch.cos(inner.mean)  # S~^-1 Cov[u~, u] is diagonal
        out = sin_squash_moments(inner.mean, inner.cov, u_max)
        return Moments(out.mean, out.cov, inner.cross * gain.unsqueeze(-2))

    return moments


def expected_saturating_cost(m: Tensor, S: Tensor, target: Tensor, sigma_c: float) -> Tensor:
    """E[1 - exp(-|y - target|^2 / sigma_c^2)] for y ~ N(m, S), exact.

    With W = (2 / sigma_c^2) I the expectation of exp(-0.5 (y - t)^T W (y - t)) is
    |I + W S|^-1/2 exp(-0.5 (m - t)^T W (I + S W)^-1 (m - t)).

    Args:
        m: (..., k) mean of the costed quantity (e.g. the contact force F, N).
        S: (..., k, k) its covariance.
        target: (k,) desired value (e.g. F_d, N).
        sigma_c: cost width, same unit as ``m``.

    Returns:
        (...,) expected cost in [0, 1].
    """
    w = 2.0 / sigma_c**2
    k = m.shape[-1]
    L = torch.linalg.cholesky(_eye_like(S, k) + w * S)
    d = (m - target).unsqueeze(-1)
    sol = torch.cholesky_solve(d, L)
    maha = w * (d * sol).sum((-2, -1))
    logdet = 2.0 * torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
    return 1.0 - torch.exp(-0.5 * (maha + logdet))


def joint_state_action(m: Tensor, S: Tensor, policy: PolicyMoments) -> Tuple[Tensor, Tensor]:
    """Gaussian over [x, u] for x ~ N(m, S) and u = policy(x).

    Returns:
        mean (..., D + F) and covariance (..., D + F, D + F) with the
        state-action block Cov[x, u] from the policy's moments.
    """
    u = policy(m, S)
    top = torch.cat([S, u.cross], dim=-1)
    bottom = torch.cat([u.cross.transpose(-1, -2), u.cov], dim=-1)
    return torch.cat([m, u.mean], dim=-1), torch.cat([top, bottom], dim=-2)


def propagate_joint(m_joint: Tensor, S_joint: Tensor, gp: GPTensors, state_dim: int,
                    include_noise: bool = False) -> Tuple[Tensor, Tensor]:
    """Advance a Gaussian over [x, u] by one GP step x' = x + delta(x, u); u is carried.

    The GP maps the joint input (D + F) to delta (D). The result is the Gaussian over
    [x', u]: Cov[x', x'] = S_xx + S_delta + C_x + C_x^T with C = Cov[[x, u], delta].
    Carrying u gives an action held over several steps its correct correlation with
    the state; :func:`propagate` instead recomputes the action from the new state.

    Args:
        m_joint: (..., D + F) mean of [x, u].
        S_joint: (..., D + F, D + F) covariance.
        gp: the dynamics GP, inputs [x, u] -> delta x, D outputs.
        state_dim: D.
        include_noise: add the GP's observation noise to delta.

    Returns:
        mean and covariance of [x', u], same shapes as the inputs.
    """
    delta = gp.moments(m_joint, S_joint, include_noise=include_noise)
    if delta.mean.shape[-1] != state_dim:
        raise ValueError(f"the GP predicts {delta.mean.shape[-1]} outputs for state_dim={state_dim}")
    pad = m_joint.shape[-1] - state_dim
    lift = torch.cat([_eye_like(S_joint, state_dim),
                      torch.zeros(pad, state_dim, dtype=S_joint.dtype, device=S_joint.device)], dim=0)
    cross = delta.cross @ lift.T  # Cov[[x, u], P delta], P = [I; 0]
    S_next = S_joint + lift @ delta.cov @ lift.T + cross + cross.transpose(-1, -2)
    return m_joint + delta.mean @ lift.T, _symmetric(S_next)


def propagate(m: Tensor, S: Tensor, policy: PolicyMoments, gp: GPTensors,
              include_noise: bool = False) -> Tuple[Tensor, Tensor]:
    """One PILCO step: x ~ N(m, S), u = policy(x), x' = x + delta(x, u) with delta from the GP.

    Returns:
        mean (..., D) and covariance (..., D, D) of the next state.
    """
    D = m.shape[-1]
    m_joint, S_joint = joint_state_action(m, S, policy)
    m_next, S_next = propagate_joint(m_joint, S_joint, gp, D, include_noise=include_noise)
    return m_next[..., :D], S_next[..., :D, :D]
