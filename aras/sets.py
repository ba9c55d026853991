"""Joint planes into joint sets, with no K asked of the user.

`watson_mixture` (the default) fits mixtures of axial Watson distributions plus a uniform
background by EM, weighting each joint by its size, and keeps the number of sets with the
best BIC: a set may be broad (low K) or tight, and stray planes fall to the background
instead of founding spurious sets. `dbscan_sin2` is the dissertation's method (DBSCAN over
planes with distance sin^2 of the angle between normals, eps 0.021, min 5) as the reference.
Both return a set id per plane, -1 for none.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from aras.orientation import unit

# The tightest a set may be, about 8 deg rms: a component tighter than a joint set's own
# scatter (its planes' waviness, their fits) finds a second set among the planes a few
# degrees off, or leaves them to the background. With the estimate exact, a cap of 200
# (4 deg) gave the 12 held-out scenes 5 spurious sets, 50 gave 2 (BENCHMARKS.md section 1,
# fourteenth session)
KAPPA_MAX = 50.0


def _log_norm(kappa: NDArray) -> NDArray:
    """log of the Watson normaliser 1 / (4 pi M(1/2, 3/2, kappa)) on the unit sphere."""
    from scipy.special import hyp1f1

    kappa = np.asarray(kappa, dtype=np.float64)
    log_m = np.where(kappa < 50, np.log(hyp1f1(0.5, 1.5, np.minimum(kappa, 50))),
                     kappa - np.log(2 * np.maximum(kappa, 1e-9))
                     + np.log1p(1 / (2 * np.maximum(kappa, 1e-9))))
    return -np.log(4 * np.pi) - log_m


def _kappa_mle(r: float) -> float:
    """Solve E[(mu . x)^2] = r for kappa: the Watson MLE given the scatter eigenvalue r."""
    from scipy.optimize import brentq
    from scipy.special import hyp1f1

    if r <= 1 / 3 + 1e-6:
        return 1e-3

    def mean_sq(k: float) -> float:  # exact: the series once used above 50 halved kappa
        return hyp1f1(1.5, 2.5, k) / (3 * hyp1f1(0.5, 1.5, k))

    if mean_sq(KAPPA_MAX) < r:
        return KAPPA_MAX
    return float(brentq(lambda k: mean_sq(k) - r, 1e-3, KAPPA_MAX))


def _init_means(x: NDArray, w: NDArray, k: int, rng: np.random.Generator) -> NDArray:
    """Axial k-means++ seeding, weighted by joint size."""
    means = [x[rng.choice(len(x), p=w / w.sum())]]
    for _ in range(1, k):
        d = np.clip(1 - np.max(np.abs(x @ np.array(means).T), axis=1) ** 2, 0, None)
        p = w * d
        if p.sum() <= 0:
            break
        means.append(x[rng.choice(len(x), p=p / p.sum())])
    return np.array(means)


def _em(x, w, k, background, rng, iterations=100):
    means = _init_means(x, w, k, rng)
    k = len(means)
    kappas = np.full(k, 20.0)
    mix = np.full(k + 1, (1 - background) / k)
    mix[-1] = background
    log_bg = -np.log(4 * np.pi)
    loglik = -np.inf
    for _ in range(iterations):
        comp = _log_norm(kappas)[None, :] + kappas[None, :] * (x @ means.T) ** 2
        logp = np.column_stack([comp, np.full(len(x), log_bg)]) + np.log(np.maximum(mix, 1e-300))
        top = logp.max(axis=1, keepdims=True)
        lse = top[:, 0] + np.log(np.exp(logp - top).sum(axis=1))
        resp = np.exp(logp - lse[:, None]) * w[:, None]
        new = float((w * lse).sum())
        for j in range(k):
            rj = resp[:, j]
            if rj.sum() < 1e-9:
                continue
            scatter = (x * rj[:, None]).T @ x / rj.sum()
            vals, vecs = np.linalg.eigh(scatter)
            means[j] = vecs[:, -1]
            kappas[j] = _kappa_mle(float(vals[-1]))
        mix = resp.sum(axis=0) / w.sum()
        mix[-1] = max(mix[-1], 1e-3)
        mix /= mix.sum()
        if abs(new - loglik) < 1e-6 * abs(new):
            loglik = new
            break
        loglik = new
    return means, kappas, mix, loglik, resp


def watson_mixture(
    normals: NDArray[np.float64],
    weights: NDArray[np.float64] | None = None,
    *,
    max_sets: int = 8,
    min_joints: int = 2,
    min_weight_fraction: float = 0.02,
    background: float = 0.05,
    restarts: int | None = None,
    seed: int = 0,
) -> NDArray[np.int64]:
    x = unit(normals).reshape(-1, 3)
    n = len(x)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    raw = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    w = raw / raw.mean()  # effective sample size stays the number of joints
    rng = np.random.default_rng(seed)
    best = None
    for k in range(1, min(max_sets, n) + 1):
        fits = [_em(x, w, k, background, rng) for _ in range(restarts or em_restarts(k))]
        means, kappas, mix, loglik, resp = max(fits, key=lambda f: f[3])
        n_params = 4 * len(means)  # axis (2), kappa, weight per set
        bic = -2 * loglik + n_params * np.log(n)
        if best is None or bic < best[0]:
            best = (bic, means, kappas, mix, resp)
    _, means, kappas, mix, resp = best
    labels = np.argmax(resp, axis=1)
    labels[labels == len(means)] = -1
    return _prune(labels, w, min_joints, min_weight_fraction)


def em_restarts(k: int) -> int:
    """EM restarts for a mixture of k sets: 4 up to 4 sets, then 2 (k - 2). The local
    optima multiply with k: with 4 at every k, a six-set scene's best 6-set fit under the
    default seed was poor enough that 2 sets won the BIC, 70 of its 100 joints in none; 8 at
    every k found the six for every seed. 8 at every k also moved one of 26 measured scenes:
    medium_d's 4-set fit, a BIC 0.5 under its 3-set one, split a scattered set's tail off as
    a set (BENCHMARKS.md section 1, nineteenth session), so up to 4 sets keep the 4 restarts
    the measured figures were made with."""
    return max(4, 2 * (k - 2))


def _prune(labels: NDArray[np.int64], w: NDArray, min_joints: int,
           min_weight_fraction: float) -> NDArray[np.int64]:
    """Sets too small to trust go to -1; the rest are numbered by decreasing weight."""
    out = np.full(len(labels), -1, dtype=np.int64)
    ids = [s for s in np.unique(labels) if s >= 0]
    kept = [s for s in ids if (labels == s).sum() >= min_joints
            and w[labels == s].sum() >= min_weight_fraction * w.sum()]
    kept.sort(key=lambda s: -w[labels == s].sum())
    for new, s in enumerate(kept):
        out[labels == s] = new
    return out


def reassign_to_nearest_set(normals: NDArray[np.float64], labels: NDArray[np.int64],
                            max_iterations: int = 20) -> NDArray[np.int64]:
    """Move each plane to the set whose mean, taken without that plane, lies nearest.

    A large plane between two sets pulls the mean of whichever set first holds it towards
    itself, and so stays there; measured against the means of the other planes alone it goes
    where its neighbours put it. Planes at -1 stay there; sets left empty are dropped.
    """
    x = unit(normals).reshape(-1, 3)
    labels = np.asarray(labels, dtype=np.int64).copy()
    member = np.flatnonzero(labels >= 0)
    if len(member) == 0:
        return labels
    outer = x[member, :, None] * x[member, None, :]
    for _ in range(max_iterations):
        own = labels[member]
        k = int(own.max()) + 1
        scatter = np.zeros((k, 3, 3))
        np.add.at(scatter, own, outer)
        count = np.bincount(own, minlength=k)
        others = np.repeat(scatter[None], len(member), axis=0)
        alone = count[own] == 1  # a set's only plane keeps the set's own mean
        rows = np.flatnonzero(~alone)
        others[rows, own[rows]] -= outer[rows]
        axes = np.linalg.eigh(others)[1][..., -1]  # (plane, set, 3)
        cos = np.abs(np.einsum("pj,psj->ps", x[member], axes))
        cos[:, count == 0] = -1.0
        new = cos.argmax(axis=1)
        if np.array_equal(new, own):
            break
        labels[member] = new
    _, labels[member] = np.unique(labels[member], return_inverse=True)
    return labels


def dbscan_sin2(normals: NDArray[np.float64], eps: float = 0.021,
                min_points: int = 5) -> NDArray[np.int64]:
    from sklearn.cluster import DBSCAN

    x = unit(normals).reshape(-1, 3)
    if len(x) == 0:
        return np.zeros(0, dtype=np.int64)
    dist = np.clip(1 - (x @ x.T) ** 2, 0, None)  # sin^2 of the angle, n and -n alike
    labels = DBSCAN(eps=eps, min_samples=min_points, metric="precomputed").fit_predict(dist)
    return _prune(labels.astype(np.int64), np.ones(len(x)), 1, 0.0)
