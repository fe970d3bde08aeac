"""Moment matching through GPs, policies, squashing and the saturating cost, against Monte Carlo.

Every analytic moment that is exact for a Gaussian input is compared with a
Monte Carlo estimate whose per-sample values have exactly that expectation
(products centred on the *analytic* mean and the true input mean), so the
tolerance is a multiple of the estimate's own standard error, not a guess.
"""
from __future__ import annotations

import pytest
import torch

from vilc_tasks.agents.gp import se_kernel
from vilc_tasks.agents.moment_matching import (
    GPTensors,
    expected_saturating_cost,
    linear_policy_moments,
    propagate,
    rbf_policy_moments,
    sin_squash_moments,
    squashed,
)

DT = torch.float64
N_MC = 200_000
SIGMAS = 5.0  # tolerance in Monte Carlo standard errors


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(2)


def random_gp(D: int, E: int, n: int, seed: int) -> GPTensors:
    """A GP with random inputs, targets and hyperparameters; beta from a real Cholesky factor."""
    g = torch.Generator().manual_seed(seed)
    X = torch.randn(n, D, generator=g, dtype=DT)
    ls = 0.6 + torch.rand(E, D, generator=g, dtype=DT)
    sf = 0.5 + torch.rand(E, generator=g, dtype=DT)
    sn = 0.01 + 0.1 * torch.rand(E, generator=g, dtype=DT)
    K = se_kernel(X, X, ls, sf).transpose(0, 1) + sn[:, None, None] * torch.eye(n, dtype=DT)
    chol = torch.linalg.cholesky(K)
    Y = torch.randn(n, E, generator=g, dtype=DT)
    beta = torch.cholesky_solve(Y.T.unsqueeze(-1), chol).squeeze(-1)
    return GPTensors(X, beta, chol, ls, sf, sn, torch.randn(E, generator=g, dtype=DT))


def random_gaussian(D: int, seed: int, scale: float = 0.4, floor: float = 0.02):
    g = torch.Generator().manual_seed(seed)
    m = 0.5 * torch.randn(D, generator=g, dtype=DT)
    A = scale * torch.randn(D, D, generator=g, dtype=DT)
    return m, A @ A.T + floor * torch.eye(D, dtype=DT)


def sample(m: torch.Tensor, S: torch.Tensor, seed: int, n: int = N_MC) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return m + torch.randn(n, m.shape[-1], generator=g, dtype=DT) @ torch.linalg.cholesky(S).T


def gp_posterior(x: torch.Tensor, gp: GPTensors):
    """Posterior mean (N, E) and latent variance (N, E) at points x (N, D)."""
    k = se_kernel(x, gp.X_train, gp.lengthscales, gp.signal_var)
    mean = gp.y_mean + (k * gp.beta).sum(-1)
    iK = torch.cholesky_inverse(gp.chol)
    var = gp.signal_var - (torch.einsum("...en,enm->...em", k, iK) * k).sum(-1)
    return mean, var


def assert_mc(analytic: torch.Tensor, values: torch.Tensor, floor: float = 1e-9) -> None:
    """|analytic - mean(values)| within SIGMAS standard errors of the mean of ``values`` (N, ...)."""
    est = values.mean(0)
    se = values.std(0) / values.shape[0] ** 0.5
    err = (analytic - est).abs()
    bound = SIGMAS * se + floor
    assert bool((err <= bound).all()), f"analytic {analytic}\nMonte Carlo {est}\nerror/bound {err / bound}"


def assert_moments_mc(moments, x: torch.Tensor, m: torch.Tensor, y: torch.Tensor, extra_var=None) -> None:
    """Check mean, covariance and Cov[x, y] of samples y (N, E) drawn with inputs x (N, D) ~ N(m, .)."""
    assert_mc(moments.mean, y)
    yc = y - moments.mean
    outer = yc.unsqueeze(-1) * yc.unsqueeze(-2)
    if extra_var is not None:
        outer = outer + torch.diag_embed(extra_var)
    assert_mc(moments.cov, outer)
    assert_mc(moments.cross, (x - m).unsqueeze(-1) * yc.unsqueeze(-2))


@pytest.mark.parametrize("include_noise", [False, True])
def test_gp_moments_match_monte_carlo(include_noise):
    gp = random_gp(D=4, E=3, n=40, seed=0)
    m, S = random_gaussian(4, seed=1)
    mom = gp.moments(m, S, include_noise=include_noise)
    x = sample(m, S, seed=2)
    mean, var = gp_posterior(x, gp)
    extra = var + gp.noise_var if include_noise else var
    assert_moments_mc(mom, x, m, mean, extra_var=extra)
    # The cross terms between outputs and the model variance are both material here.
    assert mom.cov[0, 1].abs() > 1e-2
    assert bool((var.mean(0) > 1e-2).all())
    assert bool((torch.linalg.eigvalsh(mom.cov) > 0).all())


def test_gp_moments_batched_equal_single():
    gp = random_gp(D=3, E=2, n=20, seed=3)
    ms, Ss = zip(*(random_gaussian(3, seed=s) for s in (4, 5)))
    batched = gp.moments(torch.stack(ms), torch.stack(Ss))
    for i in range(2):
        single = gp.moments(ms[i], Ss[i])
        for b, s in zip(batched, single):
            torch.testing.assert_close(b[i], s)


def test_gp_moments_point_input_is_the_posterior():
    """With a (near) zero input covariance the moments reduce to the GP posterior at m."""
    gp = random_gp(D=3, E=2, n=20, seed=6)
    m = torch.tensor([0.2, -0.1, 0.3], dtype=DT)
    mom = gp.moments(m, 1e-12 * torch.eye(3, dtype=DT))
    mean, var = gp_posterior(m[None], gp)
    torch.testing.assert_close(mom.mean, mean[0])
    torch.testing.assert_close(mom.cov, torch.diag(var[0]), atol=1e-8, rtol=1e-6)


def test_gp_moments_reject_bad_shapes():
    gp = random_gp(D=3, E=2, n=10, seed=0)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        gp.moments(torch.zeros(4, dtype=DT), torch.eye(4, dtype=DT))


def rbf_params(D: int, F: int, M: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(M, D, generator=g, dtype=DT), torch.randn(F, M, generator=g, dtype=DT),
            0.8 + torch.rand(D, generator=g, dtype=DT))


def rbf_eval(x: torch.Tensor, centres, weights, ls) -> torch.Tensor:
    phi = torch.exp(-0.5 * (((x.unsqueeze(-2) - centres) / ls) ** 2).sum(-1))  # (N, M)
    return phi @ weights.T


def test_rbf_policy_moments_match_monte_carlo():
    centres, weights, ls = rbf_params(D=3, F=2, M=10, seed=7)
    m, S = random_gaussian(3, seed=8)
    mom = rbf_policy_moments(m, S, centres, weights, ls)
    x = sample(m, S, seed=9)
    assert_moments_mc(mom, x, m, rbf_eval(x, centres, weights, ls))


def test_sin_squash_moments_match_monte_carlo():
    m = torch.tensor([0.4, 1.3, -2.0], dtype=DT)
    A = torch.tensor([[0.8, 0.0, 0.0], [0.5, 0.6, 0.0], [-0.3, 0.2, 0.4]], dtype=DT)
    S = A @ A.T
    u_max = torch.tensor([1.0, 2.0, 0.5], dtype=DT)
    mom = sin_squash_moments(m, S, u_max)
    x = sample(m, S, seed=10)
    assert_moments_mc(mom, x, m, u_max * torch.sin(x))


def test_linear_policy_with_squashing_matches_monte_carlo():
    """A linear policy keeps (x, u~) jointly Gaussian, so the squashed chain is exact."""
    g = torch.Generator().manual_seed(11)
    W, b = torch.randn(2, 3, generator=g, dtype=DT), torch.randn(2, generator=g, dtype=DT)
    u_max = torch.tensor([1.0, 3.0], dtype=DT)
    m, S = random_gaussian(3, seed=12)
    policy = squashed(lambda mm, SS: linear_policy_moments(mm, SS, W, b), u_max)
    mom = policy(m, S)
    x = sample(m, S, seed=13)
    assert_moments_mc(mom, x, m, u_max * torch.sin(x @ W.T + b))


def test_rbf_policy_with_squashing_close_to_monte_carlo():
    """RBF + squashing treats the RBF output as Gaussian (PILCO's approximation): close
    when the input spread is small against the basis widths."""
    centres, weights, ls = rbf_params(D=3, F=2, M=10, seed=14)
    u_max = torch.tensor([1.0, 2.0], dtype=DT)
    m, S = random_gaussian(3, seed=15, scale=0.05, floor=0.002)
    mom = squashed(lambda mm, SS: rbf_policy_moments(mm, SS, centres, weights, ls), u_max)(m, S)
    x = sample(m, S, seed=16)
    u = u_max * torch.sin(rbf_eval(x, centres, weights, ls))
    uc = u - u.mean(0)
    torch.testing.assert_close(mom.mean, u.mean(0), atol=2e-3, rtol=0.02)
    torch.testing.assert_close(mom.cov, uc.T @ uc / len(u), atol=1e-3, rtol=0.05)
    torch.testing.assert_close(mom.cross, (x - x.mean(0)).T @ uc / len(u), atol=1e-3, rtol=0.05)


@pytest.mark.parametrize("dim, sigma_c", [(1, 0.5), (2, 1.5)])
def test_expected_saturating_cost_matches_monte_carlo(dim, sigma_c):
    m, S = random_gaussian(dim, seed=17)
    target = torch.full((dim,), 0.3, dtype=DT)
    cost = expected_saturating_cost(m, S, target, sigma_c)
    y = sample(m, S, seed=18)
    assert_mc(cost, 1.0 - torch.exp(-((y - target) ** 2).sum(-1) / sigma_c**2))
    # A point distribution at the target costs nothing; far away costs 1.
    tiny = 1e-12 * torch.eye(dim, dtype=DT)
    assert float(expected_saturating_cost(target, tiny, target, sigma_c)) == pytest.approx(0.0, abs=1e-9)
    assert float(expected_saturating_cost(target + 50.0, tiny, target, sigma_c)) == pytest.approx(1.0)


def test_propagate_matches_monte_carlo_for_a_linear_policy():
    """With u = W x + b the state-action pair is Gaussian, so one step is exact."""
    D, F = 3, 2
    gp = random_gp(D=D + F, E=D, n=30, seed=19)
    g = torch.Generator().manual_seed(20)
    W, b = 0.5 * torch.randn(F, D, generator=g, dtype=DT), torch.randn(F, generator=g, dtype=DT)
    m, S = random_gaussian(D, seed=21, scale=0.3)
    m_next, S_next = propagate(m, S, lambda mm, SS: linear_policy_moments(mm, SS, W, b), gp)
    x = sample(m, S, seed=22)
    mean, var = gp_posterior(torch.cat([x, x @ W.T + b], -1), gp)
    x_next = x + mean  # the latent variance enters through extra_var below
    assert_mc(m_next, x_next)
    c = x_next - m_next
    assert_mc(S_next, c.unsqueeze(-1) * c.unsqueeze(-2) + torch.diag_embed(var))


def test_gradients_match_finite_differences():
    gp = random_gp(D=3, E=2, n=6, seed=23)
    centres, weights, ls = rbf_params(D=2, F=1, M=4, seed=24)
    gp_small = random_gp(D=3, E=2, n=6, seed=25)

    def through_gp(m, A):
        S = A @ A.T + 0.05 * torch.eye(3, dtype=DT)
        return gp.moments(m, S)

    def rollout_cost(m, A, w):
        S = A @ A.T + 0.05 * torch.eye(2, dtype=DT)
        policy = squashed(lambda mm, SS: rbf_policy_moments(mm, SS, centres, w, ls), torch.ones(1, dtype=DT))
        m1, S1 = propagate(m, S, policy, gp_small)
        return expected_saturating_cost(m1[..., :1], S1[..., :1, :1], torch.zeros(1, dtype=DT), 1.0)

    g = torch.Generator().manual_seed(26)
    m3 = torch.randn(3, generator=g, dtype=DT, requires_grad=True)
    A3 = (0.3 * torch.randn(3, 3, generator=g, dtype=DT)).requires_grad_()
    assert torch.autograd.gradcheck(through_gp, (m3, A3))
    m2 = torch.randn(2, generator=g, dtype=DT, requires_grad=True)
    A2 = (0.3 * torch.randn(2, 2, generator=g, dtype=DT)).requires_grad_()
    assert torch.autograd.gradcheck(rollout_cost, (m2, A2, weights.clone().requires_grad_()))
