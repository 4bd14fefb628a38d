"""The scorer behind ``rank3dgan label``: a Bayesian logistic ranker on PCA coefficients.

A mesh's score is ``s = w . x`` where x are its first K PCA coefficients over the dataset,
each divided by the spread of the first (so larger directions stay larger, and the prior
favours them). A comparison says that left beats right with probability
``sigmoid(s_left - s_right)``; "about the same" is half a win each way. w has a Gaussian prior
of precision `prior` and is fitted by Newton's method; the Laplace approximation gives its
posterior covariance, which says how sure the ranking is and which pair to ask next.

Active choice scores random candidate pairs by the mutual information between the answer and
w (BALD, Houlsby et al. 2011, in its probit closed form): it asks the pair whose answer the
scorer can least predict *because it does not know w yet*, not merely a pair it predicts as a
tie. A fraction of questions is random, so the choice never fixes on one region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PROBIT = np.sqrt(np.pi / 8.0)
"""sigmoid(x) ~ Phi(PROBIT * x)."""
_C = np.sqrt(np.pi * np.log(2.0) / 2.0)


def pca_features(verts: np.ndarray, size: int = 16, seed: int = 0) -> np.ndarray:
    """The first K PCA coefficients of every mesh, whitened (unit variance each).

    Args:
        verts: (N, V, 3) meshes in correspondence.
        size: K.
        seed: seeds the randomised SVD.

    Returns:
        (N, K) float64, each column of unit variance, in order of the variance explained.
    """
    import torch

    n = len(verts)
    size = max(1, min(size, n - 1))
    x = torch.from_numpy(np.array(verts, np.float64).reshape(n, -1))
    x = x - x.mean(0)
    gen = torch.random.fork_rng()
    with gen:
        torch.manual_seed(seed)
        u, s, _ = torch.svd_lowrank(x, q=min(size + 10, n), niter=4)
    coeffs = u[:, :size].numpy()
    return coeffs / np.maximum(coeffs.std(0), 1e-12)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _entropy_bits(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


@dataclass(frozen=True)
class RankerFit:
    """A fitted ranker: the posterior mean and covariance of w."""

    weights: np.ndarray
    """(K,) posterior mean."""
    covariance: np.ndarray
    """(K, K) Laplace posterior covariance."""
    noise: float = 0.0
    """EM's rate of reversed answers (see `fit_ranker`: not a measurement)."""

    def scores(self, features: np.ndarray) -> np.ndarray:
        """(N, K) features -> (N,) scores."""
        return features @ self.weights

    def margin(self, diff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of s_left - s_right for (P, K) feature differences."""
        return diff @ self.weights, np.einsum("pk,kl,pl->p", diff, self.covariance, diff)

    def information(self, diff: np.ndarray) -> np.ndarray:
        """(P, K) differences -> (P,) expected information (bits) of the answer about w."""
        mu, var = self.margin(diff)
        mu, var = mu * PROBIT, var * PROBIT**2
        predictive = _entropy_bits(0.5 * (1 + _erf(mu / np.sqrt(2 * (1 + var)))))
        expected = _C / np.sqrt(var + _C**2) * np.exp(-(mu**2) / (2 * (var + _C**2)))
        return predictive - expected

    def certainty(self, features: np.ndarray, draws: int = 8, seed: int = 0) -> float:
        """How sure the ranking is: mean Spearman between the posterior-mean ranking and
        rankings drawn from the posterior, on (M, K) meshes (1 = certain)."""
        rng = np.random.default_rng(seed)
        chol = np.linalg.cholesky(self.covariance + 1e-12 * np.eye(len(self.weights)))
        base = _ranks(features @ self.weights)
        w = self.weights + rng.standard_normal((draws, len(self.weights))) @ chol.T
        drawn = np.stack([_ranks(features @ v) for v in w])
        return float(np.mean([np.corrcoef(base, d)[0, 1] for d in drawn]))


def _erf(x: np.ndarray) -> np.ndarray:
    from scipy.special import erf

    return erf(x)


def _ranks(x: np.ndarray) -> np.ndarray:
    r = np.empty(len(x))
    r[np.argsort(x, kind="stable")] = np.arange(len(x))
    return r


def _newton(
    diff: np.ndarray, target: np.ndarray, weight: np.ndarray, prior: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """MAP weights of a weighted logistic ranker with soft targets, and the Hessian there.

    ``prior`` is the (K,) precision of each weight."""
    eye = np.diag(prior)
    for _ in range(25):
        p = _sigmoid(diff @ w)
        grad = diff.T @ (weight * (p - target)) + prior * w
        hess = (diff * (weight * p * (1 - p))[:, None]).T @ diff + eye
        step = np.linalg.solve(hess, grad)
        w = w - step
        if np.abs(step).max() < 1e-8:
            break
    p = _sigmoid(diff @ w)
    return w, (diff * (weight * p * (1 - p))[:, None]).T @ diff + eye


def fit_ranker(
    diff: np.ndarray,
    target: np.ndarray,
    weight: np.ndarray,
    prior: float = 10.0,
    rounds: int = 8,
    max_noise: float = 0.4,
) -> RankerFit:
    """MAP logistic ranker that allows for wrong answers, with its Laplace covariance.

    Answers are taken to be wrong (reversed) with an unknown rate eps. EM alternates the
    posterior that each decisive answer is right, given the current ranker and eps, with a
    Newton fit of the ranker to the answers as soft targets and eps as the mean posterior of
    being wrong: an answer that contradicts a confident ranker pulls it less than a plain
    logistic fit lets it. (eps trades off against the ranker's scale, so it is a robustness
    device, not a measurement of the labellers: at 15% and 30% simulated flips it settles near
    4% alike.) At 30% simulated flips EM raised the held-out Spearman of
    ``benchmarks/labels.py curve`` from 0.80 to 0.84 at 200 active answers and from 0.88 to
    0.91 at 400; at 15% it changed nothing.

    Args:
        diff: (P, K) feature differences x_left - x_right.
        target: (P,) 1 where left won, 0 where right won, 0.5 for "about the same".
        weight: (P,) weight of each comparison.
        prior: precision of the Gaussian prior on w.
        rounds: EM rounds (0: a plain logistic fit).
        max_noise: the largest eps considered.

    Returns:
        The fit (the prior alone when P = 0).
    """
    k = diff.shape[1]
    alpha = np.full(k, float(prior))
    w, hess = _newton(diff, target, weight, alpha, np.zeros(k))
    decisive = (target == 0) | (target == 1)
    noise = 0.1
    for _ in range(rounds if decisive.sum() >= 10 else 0):
        p = _sigmoid(diff @ w)
        agree = np.where(target == 1, p, 1 - p)
        right = (1 - noise) * agree / ((1 - noise) * agree + noise * (1 - agree))
        soft = np.where(decisive, np.where(target == 1, right, 1 - right), target)
        noise = float(np.clip(np.mean(1 - right[decisive]), 1e-3, max_noise))
        w, hess = _newton(diff, soft, weight, alpha, w)
    return RankerFit(w, np.linalg.inv(hess), noise if rounds and decisive.sum() >= 10 else 0.0)


def answer_targets(answers: list[str] | tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Answers -> (targets, usable) for `fit_ranker`: left 1, right 0, same 0.5; unsure unused."""
    table = {"left": 1.0, "right": 0.0, "same": 0.5}
    target = np.array([table.get(a, np.nan) for a in answers], np.float64)
    return np.nan_to_num(target), ~np.isnan(target)


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two (N,) arrays."""
    return float(np.corrcoef(_ranks(np.asarray(a)), _ranks(np.asarray(b)))[0, 1])
