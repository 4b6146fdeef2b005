"""The swap heuristic of Algorithm 5 (section 3.8.1): inducing inputs for training inputs.

One swap removes the inducing input whose removal increases the NLML least and
adds the training input whose addition decreases it most, and is kept only if the exact NLML is
lower than before; the loop ends at the first swap that does not improve (line 9 of Algorithm 5
runs over every training input). Ranking all M removals and n additions exactly would cost
O(n M^2) each. Instead every candidate is ranked by a cheap estimate and only the best few are
evaluated exactly; a swap is accepted on the exact value alone, so the swap step never increases
the NLML. The estimate: adding or removing one inducing input changes the FITC covariance
``C = Q_nn + Gamma`` by ``sign (u u^T - diag(u^2))`` for one vector u (removal of inducing
input m: ``u = K_nM K_MM^{-1} e_m / (K_MM^{-1})_mm^{1/2}``; addition of training input x_j:
``u = (k(X, x_j) - Q_nj) / s_j^{1/2}`` with the Schur complement ``s_j = k(x_j, x_j) - Q_jj``).
The rank-one part and the ``exact_coordinates`` largest diagonal changes (relative to Gamma) are
treated exactly by the matrix determinant lemma and the Woodbury identity on C, the remaining
diagonal changes to first order (``d nlml = 1/2 tr((C^{-1} - C^{-1} y y^T C^{-1}) dC)``). With
``exact_coordinates >= n`` the estimate is the exact NLML change.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.kernel import se_ard_gram_per_target
from pilco_cli.gp.model import GPHyperparameters
from pilco_cli.gp.sparse import FitcProblem, fitc_factors, target_hyperparameters

MIN_SCHUR = 1e-12  # relative to alpha^2: below it, k(x, x) - Q_xx is rounding noise


@dataclasses.dataclass(frozen=True)
class SwapResult:
    """Outcome of :func:`swap_inducing_inputs`: the new inducing inputs (M, D), the exact NLML
    before and after, the number of accepted swaps and of exact NLML evaluations."""

    inducing_inputs: np.ndarray
    nlml_start: float
    nlml: float
    swaps: int
    exact_evaluations: int


def _statistics(inducing, mask, inputs, targets, hyper, jitters):
    """Per target: Gamma (n,), G = chol_a^{-1} V Gamma^{-1} (M, n) so that C^{-1} = Gamma^{-1}
    - G^T G, a = C^{-1} y (n,), diag C^{-1} (n,), V (M, n) and L^{-1} (M, M)."""
    identity = jnp.eye(inducing.shape[0])
    solve = jax.scipy.linalg.solve_triangular
    rows = []
    for target in range(targets.shape[1]):
        y = targets[:, target]
        factors = fitc_factors(
            inducing, mask, inputs, y, *target_hyperparameters(hyper, target), jitters[target]
        )
        projector = solve(factors.chol_a, factors.whitened / factors.gamma, lower=True)
        weights = y / factors.gamma - projector.T @ (projector @ y)
        diagonal = 1.0 / factors.gamma - jnp.sum(projector**2, axis=0)
        chol_inv = solve(factors.chol_mm, identity, lower=True)
        rows.append((factors.gamma, projector, weights, diagonal, factors.whitened, chol_inv))
    return tuple(jnp.stack(column) for column in zip(*rows, strict=True))


_statistics_jit = jax.jit(_statistics)
_gram_jit = jax.jit(se_ard_gram_per_target)


def estimated_changes(
    gamma: np.ndarray,
    projector: np.ndarray,
    weights: np.ndarray,
    inverse_diagonal: np.ndarray,
    vectors: np.ndarray,
    sign: float,
    exact_coordinates: int,
) -> np.ndarray:
    """Estimated NLML changes (J,) of one target for ``C -> C + sign (u u^T - diag(u^2))``.

    ``vectors`` (n, J) holds one u per column; ``gamma``, ``projector`` (G), ``weights``
    (``C^{-1} y``) and ``inverse_diagonal`` come from :func:`_statistics`. The rank-one part and
    the ``exact_coordinates`` largest relative diagonal changes are exact (determinant lemma and
    Woodbury identity on C, ``C^{-1} = Gamma^{-1} - G^T G``), the rest first order. Candidates
    whose updated C is not positive definite get ``inf``.
    """
    n, count = vectors.shape
    k = int(min(max(exact_coordinates, 0), n))
    inverse_times = vectors / gamma[:, None] - projector.T @ (projector @ vectors)  # (n, J)
    diagonal_change = -sign * vectors**2  # (n, J)
    slope = 0.5 * (inverse_diagonal - weights**2)  # d nlml / d C_ii
    first_order = diagonal_change.T @ slope
    relative_change = -np.abs(diagonal_change) / gamma[:, None]
    chosen = (
        np.argpartition(relative_change, k - 1, axis=0)[:k]
        if k
        else np.zeros((0, count), dtype=np.intp)
    )  # (k, J): the coordinates treated exactly
    chosen_change = np.take_along_axis(diagonal_change, chosen, axis=0)
    first_order = first_order - np.sum(chosen_change * slope[chosen], axis=0)
    chosen_projector = np.transpose(projector[:, chosen], (2, 1, 0))  # (J, k, M)
    block = -chosen_projector @ np.transpose(chosen_projector, (0, 2, 1))
    block[:, np.arange(k), np.arange(k)] += (1.0 / gamma[chosen]).T
    cross = np.take_along_axis(inverse_times, chosen, axis=0).T  # (J, k)
    # Z = [u, e_chosen], S = diag(sign, chosen changes), H = Z^T C^{-1} Z, b = Z^T C^{-1} y.
    h = np.empty((count, k + 1, k + 1))
    h[:, 0, 0] = np.sum(vectors * inverse_times, axis=0)
    h[:, 0, 1:] = cross
    h[:, 1:, 0] = cross
    h[:, 1:, 1:] = block
    scales = np.concatenate([np.full((count, 1), sign), chosen_change.T], axis=1)  # (J, k+1)
    b = np.concatenate([(vectors.T @ weights)[:, None], weights[chosen].T], axis=1)
    system = np.eye(k + 1) + scales[:, :, None] * h
    det_sign, log_det = np.linalg.slogdet(system)
    solved = np.linalg.solve(system, (scales * b)[:, :, None])[:, :, 0]
    change = 0.5 * log_det - 0.5 * np.sum(b * solved, axis=1) + first_order
    return np.where((det_sign > 0) & np.isfinite(change), change, np.inf)


def removal_vectors(whitened: np.ndarray, chol_inv: np.ndarray) -> np.ndarray:
    """u (n, M) of removing each inducing input: ``K_nM K_MM^{-1} e_m / (K_MM^{-1})_mm^{1/2}``."""
    columns = whitened.T @ chol_inv  # K_nM K_MM^{-1} = V^T L^{-1}
    return columns / np.sqrt(np.sum(chol_inv**2, axis=0))[None, :]


def addition_vectors(
    whitened: np.ndarray, gram_nn: np.ndarray, prior_variance: float, min_schur: float
) -> tuple[np.ndarray, np.ndarray]:
    """u (n, n) of adding each training input as an inducing input, and which are valid.

    ``u_j = (K_nj - Q_nj) / s_j^{1/2}`` with ``s_j = prior_variance - Q_jj`` (prior_variance is
    alpha^2 plus the K_MM jitter); a candidate with ``s_j <= min_schur`` is invalid (s_j is
    rounding noise there; s_j can be tiny and the candidate still useful when the data are
    redundant, so the bound sits at the rounding level, not higher).
    """
    residual = gram_nn - whitened.T @ whitened
    schur = prior_variance - np.sum(whitened**2, axis=0)
    valid = schur > min_schur
    return residual / np.sqrt(np.where(valid, schur, 1.0))[None, :], valid


class SwapProblem(FitcProblem):
    """A :class:`~pilco_cli.gp.sparse.FitcProblem` that also gives the statistics the estimates
    of the swap heuristic need."""

    def statistics(self, inducing: np.ndarray, mask: np.ndarray):
        """``(jitters, [Gamma, G, a, diag C^{-1}, V, L^{-1}])`` of :func:`_statistics`, per target
        (stacked, NumPy), with the ladder jitters that made every target's K_MM factorize."""
        arguments = self.arguments(inducing, mask)

        def evaluate(jitters):
            result = _statistics_jit(*arguments, jitters)
            # Gamma is NaN where K_MM did not factorize (A = I + ... always does).
            return np.isfinite(np.asarray(result[0])).all(axis=1), result

        jitters, result = self.stable(evaluate)
        return jitters, [np.asarray(value) for value in result]


def _removal_estimates(stats, exact_coordinates: int) -> np.ndarray:
    """Estimated NLML change (M,), summed over targets, of removing each inducing input."""
    gamma, projector, weights, diagonal, whitened, chol_inv = stats
    return sum(
        estimated_changes(
            gamma[e],
            projector[e],
            weights[e],
            diagonal[e],
            removal_vectors(whitened[e], chol_inv[e]),
            -1.0,
            exact_coordinates,
        )
        for e in range(len(gamma))
    )


def _addition_estimates(stats, jitters, grams_nn, signal, exact_coordinates: int) -> np.ndarray:
    """Estimated NLML change (n,), summed over targets, of adding each training input (inf:
    invalid), from the statistics of the set with the removed inducing input masked."""
    gamma, projector, weights, diagonal, whitened, _ = stats
    total = np.zeros(gamma.shape[1])
    for e in range(len(gamma)):
        vectors, valid = addition_vectors(
            whitened[e], grams_nn[e], signal[e] + jitters[e], MIN_SCHUR * signal[e]
        )
        change = estimated_changes(
            gamma[e], projector[e], weights[e], diagonal[e], vectors, 1.0, exact_coordinates
        )
        total += np.where(valid, change, np.inf)
    return total


def swap_inducing_inputs(
    hyperparameters: GPHyperparameters,
    inducing_inputs: np.ndarray,
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    max_swaps: int = 20,
    min_improvement: float = 0.0,
    removal_checks: int = 2,
    addition_checks: int = 4,
    exact_coordinates: int = 16,
    jitter_floor: float,
) -> SwapResult:
    """Algorithm 5: swap inducing inputs for training inputs while the exact NLML (2.29) drops.

    Each round ranks all M removals and all n additions by the estimate of this module's
    docstring, evaluates the best ``removal_checks`` removals and then the best
    ``addition_checks`` additions exactly, and keeps the best exact pair if it lowers the exact
    NLML summed over targets by more than ``min_improvement`` (0: any decrease, as in Algorithm
    5); otherwise the inducing inputs are left as they were and the loop ends. At most
    ``max_swaps`` swaps. ``inputs`` (n, D), ``targets`` (n, E), float64 arrays.
    """
    inducing = np.array(inducing_inputs, dtype=np.float64)
    inputs = np.asarray(inputs, dtype=np.float64)
    size = inducing.shape[0]
    problem = SwapProblem(hyperparameters, inputs, targets, jitter_floor)
    full_mask = np.ones(size)
    current = problem.nlml(inducing, full_mask)
    start = current
    swaps = 0
    if max_swaps < 1:
        return SwapResult(inducing, start, current, swaps, problem.evaluations)
    grams_nn = np.asarray(
        _gram_jit(
            problem.inputs,
            problem.inputs,
            problem.hyper.log_lengthscales,
            problem.hyper.log_signal_std,
        )
    )
    while swaps < max_swaps:
        _, stats = problem.statistics(inducing, full_mask)
        removal = _removal_estimates(stats, exact_coordinates)
        best_removal, removed_nlml = None, np.inf
        for index in np.argsort(removal)[: max(removal_checks, 1)]:
            mask = full_mask.copy()
            mask[index] = 0.0
            value = problem.nlml(inducing, mask)
            if value < removed_nlml:
                best_removal, removed_nlml = int(index), value
        if best_removal is None:
            break
        mask = full_mask.copy()
        mask[best_removal] = 0.0
        jitters, stats = problem.statistics(inducing, mask)
        addition = _addition_estimates(stats, jitters, grams_nn, problem.signal, exact_coordinates)
        best_inducing, best_value = None, np.inf
        for index in np.argsort(addition)[: max(addition_checks, 1)]:
            if not np.isfinite(addition[index]):
                break
            candidate = inducing.copy()
            candidate[best_removal] = inputs[index]
            value = problem.nlml(candidate, full_mask)
            if value < best_value:
                best_inducing, best_value = candidate, value
        if best_inducing is None or not best_value < current - min_improvement:
            break
        inducing, current = best_inducing, best_value
        swaps += 1
    return SwapResult(inducing, start, current, swaps, problem.evaluations)
