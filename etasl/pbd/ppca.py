"""Probabilistic PCA of a population of stacked trajectory vectors.

The model of a vector f (dimension D = N * dof) with q hidden shape parameters x:

    f = H x + b + eps,    x ~ N(0, I_q),    eps ~ N(0, Sigma)
    =>  f ~ N(b, C),      C = H H^T + Sigma.

Plain pPCA (:meth:`PPCAModel.fit`, Tipping and Bishop) has the isotropic residual Sigma = sigma^2 I and
the maximum likelihood in closed form, from the n sample vectors f_i:

    b       = (1/n) sum f_i                                  the sample mean
    S       = (1/n) sum (f_i - b)(f_i - b)^T = U diag(lambda) U^T,   lambda_1 >= lambda_2 >= ...
    sigma^2 = (1 / (D - q)) sum_{j > q} lambda_j               the mean of the discarded eigenvalues
    H       = U_q (Lambda_q - sigma^2 I)^(1/2)                 (up to a rotation of x; columns are
                                                               orthogonal, signs fixed: largest entry > 0)

so C has the eigenvectors of S, the eigenvalues lambda_1..lambda_q, and sigma^2 in every other direction,
and trace(C) = trace(S). The eigen decomposition comes from the SVD of the n x D centered data, so the
cost is O(n D min(n, D)); with fewer samples than dimensions (the usual case) lambda_j = 0 for j >= n.
The predictive model of trajectories (predictive.py, what TrajectoryModel.fit builds by default) keeps
b and the directions U_q but widens H for the few demonstrations and has a per-time-step, correlated
residual Sigma (noise.py); everything below holds for any Sigma.

Choice of q (``n_modes="auto"``, the default, no tuning): the smallest q whose modes explain a
fraction ``explained`` (default 0.95) of the total variance trace(S), capped by n - 1 (the rank of S)
and by D - 1, and counting only eigenvalues above the noise floor. ``n_modes=None`` keeps every mode
above the floor (at most n - 1); an integer asks for that many.

Noise floor: with q = n - 1 (always the case with 2 demonstrations) the discarded eigenvalues are all
zero and the maximum likelihood sigma^2 = 0 (a singular C). sigma^2 is therefore at least
``noise_floor`` (default 1e-6 * trace(S) / D, and at least 1e-12 * (1 + mean(b^2))), so that C is always
positive definite. Note that with n < D the closed form underestimates the per-entry noise of the
demonstrations (it spreads the residual variance of n - 1 - q directions over D - q).

Conditioning (partial observation): observing the entries o of f with extra observation noise r,
f_o = H_o x + b_o + eps_o + r-noise, R = Sigma_oo + r I, and a prior x ~ N(m0, P0) (default N(0, I)):

    P = (P0^-1 + H_o^T R^-1 H_o)^-1,     m = P (P0^-1 m0 + H_o^T R^-1 (f_o - b_o))

and the rest u of the trajectory is the Gaussian conditional of the joint (f_u, f_o): mean
b_u + H_u m0 + C_uo S^-1 nu, covariance C_uu - C_uo S^-1 C_ou, with C = H P0 H^T + Sigma, S = C_oo + r I,
nu = f_o - b_o - H_o m0 (with a diagonal Sigma this is H_u m + b_u and H_u P H_u^T + Sigma_uu).

Consistency: the normalized innovation squared of the observation under the model's predictive
distribution, NIS = nu^T S^-1 nu, is chi-square with m = len(o) degrees of freedom when the observation
comes from the model; it is consistent when NIS is below the chi-square quantile of the given probability
(default 0.99).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ..errors import SpecError
from .noise import Noise

DEFAULT_EXPLAINED = 0.95
RELATIVE_NOISE_FLOOR = 1e-6


@dataclass(frozen=True)
class Gaussian:
    """A Gaussian N(mean, covariance)."""

    mean: np.ndarray
    covariance: np.ndarray

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    def mahalanobis(self, value: np.ndarray) -> float:
        """sqrt((value - mean)^T covariance^-1 (value - mean))."""
        diff = np.asarray(value, dtype=float) - self.mean
        return float(np.sqrt(diff @ linalg.cho_solve(linalg.cho_factor(self.covariance), diff)))


@dataclass(frozen=True)
class Prediction:
    """The predicted entries (indices into f) of a trajectory vector, and the latent posterior used."""

    indices: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray
    latent: Gaussian

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


@dataclass(frozen=True)
class Consistency:
    """NIS of an observation, its chi-square threshold at ``probability`` and the verdict."""

    nis: float
    dof: int
    threshold: float
    probability: float

    @property
    def consistent(self) -> bool:
        return self.nis <= self.threshold

    @property
    def p_value(self) -> float:
        """The probability of an NIS at least this large for an observation from the model."""
        from scipy.stats import chi2  # scipy.stats takes 0.3 s to import: only when asked

        return float(chi2.sf(self.nis, self.dof))


@dataclass(frozen=True)
class PPCAModel:
    """b (D,), H (D x q), the residual (noise.py), and the eigenvalues of the sample covariance (descending)."""

    mean: np.ndarray
    modes: np.ndarray
    noise: Noise
    eigenvalues: np.ndarray
    n_samples: int

    # --- fitting --------------------------------------------------------------------------------
    @classmethod
    def fit(cls, vectors: np.ndarray, n_modes: int | str | None = "auto", explained: float = DEFAULT_EXPLAINED,
            noise_floor: float | None = None) -> "PPCAModel":
        """The closed-form maximum likelihood pPCA (isotropic residual) of the rows of ``vectors`` (n x D)."""
        data = _checked_vectors(vectors)
        n, dim = data.shape
        mean, eigenvalues, vt = sample_eigen(data)
        floor = _noise_floor(noise_floor, eigenvalues, mean, dim)
        q = _choose_modes(n_modes, explained, eigenvalues, floor, n, dim)
        sigma2 = max(float(eigenvalues[q:].sum()) / (dim - q), floor)
        modes = vt[:q].T * np.sqrt(np.maximum(eigenvalues[:q] - sigma2, 0.0))
        return cls(mean, fix_signs(modes), Noise.isotropic(sigma2, dim), eigenvalues, n)

    @property
    def dimension(self) -> int:
        return self.mean.size

    @property
    def n_modes(self) -> int:
        return self.modes.shape[1]

    @property
    def noise_variance(self) -> float:
        """sigma^2 of an isotropic residual; the mean variance of the entries otherwise."""
        return float(np.mean(self.noise.variance))

    @property
    def explained_variance_ratio(self) -> float:
        """The fraction of trace(S) that the q modes' eigenvalues hold."""
        total = float(self.eigenvalues.sum())
        return float(self.eigenvalues[: self.n_modes].sum() / total) if total > 0 else 1.0

    def covariance(self) -> np.ndarray:
        """C = H H^T + Sigma (dense D x D)."""
        return self.modes @ self.modes.T + self.noise.covariance()

    # --- density and generation -----------------------------------------------------------------
    def log_likelihood(self, vectors: np.ndarray) -> np.ndarray:
        """log N(f; b, C) of each row (or of one vector)."""
        data = np.atleast_2d(np.asarray(vectors, dtype=float))
        self._check_dimension(data.shape[1], "log_likelihood")
        factor = _cholesky(self.covariance(), "the model covariance")
        whitened = linalg.solve_triangular(factor, (data - self.mean).T, lower=True)
        logdet = 2.0 * np.sum(np.log(np.diag(factor)))
        result = -0.5 * (self.dimension * np.log(2 * np.pi) + logdet + np.sum(whitened**2, axis=0))
        return result if np.ndim(vectors) == 2 else result[0]

    def generate(self, x: ArrayLike) -> np.ndarray:
        """The noise-free trajectory vector b + H x of given shape parameters."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.n_modes:
            raise SpecError(f"generate: expected {self.n_modes} shape parameters, got {x.size}")
        return self.mean + self.modes @ x

    def sample(self, n: int, seed: int | np.random.Generator | None = None, noise: bool = True) -> np.ndarray:
        """n vectors (n x D) drawn from the model: x ~ N(0, I), f = H x + b (+ eps ~ N(0, Sigma))."""
        rng = np.random.default_rng(seed)
        x = rng.standard_normal((n, self.n_modes))
        f = self.mean + x @ self.modes.T
        if noise:
            factor = _cholesky(self.noise.covariance(), "the residual covariance")
            f = f + rng.standard_normal(f.shape) @ factor.T
        return f

    # --- conditioning ---------------------------------------------------------------------------
    def prior(self) -> Gaussian:
        """The prior of the shape parameters, N(0, I)."""
        return Gaussian(np.zeros(self.n_modes), np.eye(self.n_modes))

    def latent_posterior(self, values: ArrayLike, observed=None, noise: float = 0.0,
                         prior: Gaussian | None = None) -> Gaussian:
        """p(x | f_o): the shape parameters given the observed entries (all entries when observed is None)."""
        obs, f_o, r = self._observation(values, observed, noise)
        return condition(self.modes[obs], f_o - self.mean[obs], r, prior or self.prior())

    def predict(self, values: ArrayLike, observed, noise: float = 0.0, prior: Gaussian | None = None,
                targets=None) -> Prediction:
        """The entries ``targets`` (default: the unobserved ones) given the observed entries."""
        obs, f_o, r = self._observation(values, observed, noise)
        prior = prior or self.prior()
        _check_prior(prior, self.n_modes)
        latent = condition(self.modes[obs], f_o - self.mean[obs], r, prior)
        if targets is None:
            targets = np.setdiff1d(np.arange(self.dimension), obs)
        else:
            targets = self._indices(targets, "targets")
        h_o, h_u = self.modes[obs], self.modes[targets]
        both = np.concatenate([targets, obs])
        sigma = self.noise.covariance(both)
        c_uo = h_u @ prior.covariance @ h_o.T + sigma[: targets.size, targets.size:]
        c_uu = h_u @ prior.covariance @ h_u.T + sigma[: targets.size, : targets.size]
        factor = _cholesky(h_o @ prior.covariance @ h_o.T + r, "the covariance of the observation")
        gain = linalg.cho_solve((factor, True), c_uo.T).T
        mean = self.mean[targets] + h_u @ prior.mean + gain @ (f_o - self.mean[obs] - h_o @ prior.mean)
        return Prediction(targets, mean, _symmetric(c_uu - gain @ c_uo.T), latent)

    def consistency(self, values: ArrayLike, observed=None, noise: float = 0.0, prior: Gaussian | None = None,
                    probability: float = 0.99) -> Consistency:
        """NIS of the observation under N(H_o m0 + b_o, H_o P0 H_o^T + R) against the chi-square quantile."""
        obs, f_o, r = self._observation(values, observed, noise)
        return consistency(self.modes[obs], f_o - self.mean[obs], r, prior or self.prior(), probability)

    # --- helpers --------------------------------------------------------------------------------
    def _observation(self, values, observed, noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The observed indices, their values and R = Sigma_oo + noise I."""
        obs = np.arange(self.dimension) if observed is None else self._indices(observed, "observed")
        f_o = np.asarray(values, dtype=float).reshape(-1)
        if f_o.size == self.dimension and obs.size != self.dimension:
            f_o = f_o[obs]  # a full-length vector with a selection of observed entries
        if f_o.size != obs.size:
            raise SpecError(f"{obs.size} observed entries but {f_o.size} values")
        if not np.all(np.isfinite(f_o)):
            raise SpecError("the observed values contain NaN or infinite values")
        if not (np.isfinite(noise) and noise >= 0):
            raise SpecError(f"observation noise = {noise} must be a finite variance >= 0")
        return obs, f_o, self.noise.covariance(obs) + float(noise) * np.eye(obs.size)

    def _indices(self, selection, what: str) -> np.ndarray:
        selection = np.asarray(selection)
        if selection.dtype == bool:
            if selection.shape != (self.dimension,):
                raise SpecError(f"{what}: a mask needs {self.dimension} entries, got {selection.shape}")
            return np.flatnonzero(selection)
        indices = selection.astype(int).reshape(-1)
        if indices.size == 0 or indices.min() < 0 or indices.max() >= self.dimension:
            raise SpecError(f"{what}: indices must be in [0, {self.dimension}) and not empty")
        if np.unique(indices).size != indices.size:
            raise SpecError(f"{what}: indices must not repeat")
        return indices

    def _check_dimension(self, size: int, where: str) -> None:
        if size != self.dimension:
            raise SpecError(f"{where}: vectors of dimension {self.dimension} expected, got {size}")


def condition(h_o: np.ndarray, residual: np.ndarray, noise, prior: Gaussian) -> Gaussian:
    """The posterior of x for residual = H_o x + eps, eps ~ N(0, R), x ~ prior (information form):
    P = (P0^-1 + H_o^T R^-1 H_o)^-1,  m = P (P0^-1 m0 + H_o^T R^-1 residual); ``noise`` is R or a variance."""
    _check_prior(prior, h_o.shape[1])
    r_inv_h, r_inv_res = _solve_noise(noise, h_o, residual)
    prior_info = _inverse_spd(prior.covariance)
    covariance = _inverse_spd(prior_info + h_o.T @ r_inv_h)
    mean = covariance @ (prior_info @ prior.mean + h_o.T @ r_inv_res)
    return Gaussian(mean, _symmetric(covariance))


def consistency(h_o: np.ndarray, residual: np.ndarray, noise, prior: Gaussian,
                probability: float = 0.99) -> Consistency:
    """NIS = nu^T S^-1 nu, nu = residual - H_o m0, S = H_o P0 H_o^T + R (``noise``: R or a variance),
    with its chi-square threshold at ``probability`` for len(residual) degrees of freedom."""
    if not 0.0 < probability < 1.0:
        raise SpecError(f"consistency: probability = {probability} must be in (0, 1)")
    _check_prior(prior, h_o.shape[1])
    innovation = residual - h_o @ prior.mean
    r = np.asarray(noise, dtype=float)
    r = r * np.eye(innovation.size) if r.ndim == 0 else r
    factor = _cholesky(h_o @ prior.covariance @ h_o.T + r, "the covariance of the observation")
    nis = float(np.sum(linalg.solve_triangular(factor, innovation, lower=True) ** 2))
    return Consistency(nis, innovation.size, chi2_quantile(probability, innovation.size), probability)


def chi2_quantile(probability: float, dof: int) -> float:
    from scipy.stats import chi2  # scipy.stats takes 0.3 s to import: only when asked

    return float(chi2.ppf(probability, dof))


def sample_eigen(data: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sample mean, the eigenvalues of the (1/n) sample covariance and its eigenvectors (rows of vt)."""
    mean = data.mean(axis=0)
    _, singular, vt = linalg.svd(data - mean, full_matrices=False)
    return mean, singular**2 / data.shape[0], vt


def _solve_noise(noise, h_o: np.ndarray, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R^-1 H_o and R^-1 residual for R a variance (R = variance I) or a covariance matrix."""
    r = np.asarray(noise, dtype=float)
    if r.ndim == 0:
        return h_o / float(r), residual / float(r)
    factor = _cholesky(r, "the observation noise covariance")
    return linalg.cho_solve((factor, True), h_o), linalg.cho_solve((factor, True), residual)


def _cholesky(matrix: np.ndarray, what: str) -> np.ndarray:
    """The lower Cholesky factor; a SpecError when ``matrix`` is not positive definite."""
    try:
        return linalg.cholesky(_symmetric(np.atleast_2d(matrix)), lower=True)
    except linalg.LinAlgError:
        raise SpecError(f"{what} is not positive definite") from None


def _check_prior(prior: Gaussian, q: int) -> None:
    mean, cov = np.asarray(prior.mean), np.asarray(prior.covariance)
    if mean.shape != (q,) or cov.shape != (q, q):
        raise SpecError(f"the prior of the shape parameters must have {q} entries and a {q} x {q} covariance, "
                        f"got {mean.shape} and {cov.shape}")


def _checked_vectors(vectors) -> np.ndarray:
    data = np.asarray(vectors, dtype=float)
    if data.ndim != 2:
        raise SpecError(f"pPCA: expected n x D vectors, got an array of shape {data.shape}")
    if data.shape[0] < 2:
        raise SpecError(f"pPCA: needs at least 2 vectors (demonstrations), got {data.shape[0]}")
    if data.shape[1] < 2:
        raise SpecError(f"pPCA: vectors need at least 2 entries, got {data.shape[1]}")
    if not np.all(np.isfinite(data)):
        raise SpecError("pPCA: the vectors contain NaN or infinite values")
    return data


def _noise_floor(noise_floor: float | None, eigenvalues: np.ndarray, mean: np.ndarray, dim: int) -> float:
    if noise_floor is not None:
        if not (np.isfinite(noise_floor) and noise_floor > 0):
            raise SpecError(f"pPCA: noise_floor = {noise_floor} must be a finite number > 0")
        return float(noise_floor)
    relative = RELATIVE_NOISE_FLOOR * float(eigenvalues.sum()) / dim
    return max(relative, 1e-12 * (1.0 + float(np.mean(mean**2))))


def _choose_modes(n_modes, explained: float, eigenvalues: np.ndarray, floor: float, n: int, dim: int) -> int:
    usable = min(int(np.sum(eigenvalues > floor)), n - 1, dim - 1)
    if isinstance(n_modes, str):
        if n_modes != "auto":
            raise SpecError(f"pPCA: n_modes = {n_modes!r}; valid: 'auto', None or an integer")
        if not 0.0 < explained <= 1.0:
            raise SpecError(f"pPCA: explained = {explained} must be in (0, 1]")
        total = float(eigenvalues.sum())
        if usable == 0 or total <= 0:
            return 0
        cumulative = np.cumsum(eigenvalues) / total
        return min(int(np.searchsorted(cumulative, explained - 1e-12)) + 1, usable)
    if n_modes is None:
        return usable
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 0:
        raise SpecError(f"pPCA: n_modes = {n_modes!r} must be 'auto', None or an integer >= 0")
    if n_modes > min(n - 1, dim - 1):
        raise SpecError(f"pPCA: n_modes = {n_modes} is more than {min(n - 1, dim - 1)}, "
                        f"the most {n} vectors of dimension {dim} support")
    return int(n_modes)


def fix_signs(modes: np.ndarray) -> np.ndarray:
    """Each column turned so that its entry of largest magnitude is positive (a reproducible choice)."""
    if modes.size == 0:
        return modes
    largest = modes[np.argmax(np.abs(modes), axis=0), np.arange(modes.shape[1])]
    return modes * np.where(largest < 0, -1.0, 1.0)


def _inverse_spd(matrix: np.ndarray) -> np.ndarray:
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    if matrix.size == 0:
        return matrix
    try:
        factor = linalg.cho_factor(matrix)
    except linalg.LinAlgError:
        raise SpecError("a covariance (or information) matrix is not positive definite") from None
    return linalg.cho_solve(factor, np.eye(matrix.shape[0]))


def _symmetric(matrix: np.ndarray) -> np.ndarray:
    return 0.5 * (matrix + matrix.T)
