"""Moment matching of GPs at Gaussian inputs against Monte Carlo, quadrature and differences.

The Monte Carlo and quadrature references evaluate a GP written from scratch with NumPy at
sampled (or quadrature) inputs; moments of the predictive distribution then follow from the law
of total variance: cov of the latent means plus the mean of the latent variances (diagonal).
"""

from __future__ import annotations

import numpy as np
import pytest

from pilco_cli import gp
from pilco_cli._jax import jax, jnp


class NumpyGP:
    """Latent mean and variance of E independent SE-ARD GPs (eqs. 2.11-2.12), plain NumPy."""

    def __init__(self, inputs, targets, hyper):
        self.inputs = inputs
        self.ell = np.exp(hyper.log_lengthscales)
        self.signal = np.exp(2.0 * hyper.log_signal_std)
        self.weights, self.inverses = [], []
        for a in range(targets.shape[1]):
            gram = self.kernel(a, inputs, inputs)
            gram += np.exp(2.0 * hyper.log_noise_std[a]) * np.eye(len(inputs))
            inverse = np.linalg.inv(gram)
            self.inverses.append(inverse)
            self.weights.append(inverse @ targets[:, a])

    def kernel(self, a, first, second):
        left, right = first / self.ell[a], second / self.ell[a]
        squared = np.sum(left**2, 1)[:, None] + np.sum(right**2, 1)[None, :] - 2.0 * left @ right.T
        return self.signal[a] * np.exp(-0.5 * np.maximum(squared, 0.0))

    def latent(self, points):
        means, variances = [], []
        for a in range(len(self.weights)):
            cross = self.kernel(a, points, self.inputs)
            means.append(cross @ self.weights[a])
            variances.append(self.signal[a] - np.sum((cross @ self.inverses[a]) * cross, 1))
        return np.stack(means, 1), np.stack(variances, 1)


def random_model(rng, num_points, dim, num_targets, lengthscale_range=(0.7, 2.0)):
    """A GP conditioned on noisy data from a smooth function, with random hyperparameters."""
    inputs = rng.normal(size=(num_points, dim))
    mixing = rng.normal(size=(dim, num_targets)) / np.sqrt(dim)
    targets = np.sin(2.0 * inputs @ mixing) + 0.3 * np.cos(inputs[:, :1])
    targets += 0.05 * rng.normal(size=targets.shape)
    hyper = gp.GPHyperparameters(
        np.log(rng.uniform(*lengthscale_range, size=(num_targets, dim))),
        np.log(rng.uniform(0.5, 1.5, size=num_targets)),
        np.log(rng.uniform(0.05, 0.2, size=num_targets)),
    )
    return gp.build_model(inputs, targets, hyper), NumpyGP(inputs, targets, hyper)


def correlated_covariance(rng, dim, scale, correlation):
    """A covariance with strongly correlated entries (all pairwise correlations near the given)."""
    rotation, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    stds = scale * rng.uniform(0.5, 1.5, size=dim)
    base = correlation * np.ones((dim, dim)) + (1.0 - correlation) * np.eye(dim)
    mixed = rotation @ np.diag(rng.uniform(0.8, 1.2, size=dim)) @ rotation.T
    cov = base @ mixed @ base.T
    root = np.sqrt(np.diag(cov))
    return stds[:, None] * stds[None, :] * cov / (root[:, None] * root[None, :])


def monte_carlo_moments(reference, mu, sigma, num_samples, seed, model_variance=True):
    """Sample moments and their standard errors of (h(x), x) for x ~ N(mu, sigma)."""
    rng = np.random.default_rng(seed)
    points = rng.multivariate_normal(mu, sigma, size=num_samples, method="cholesky")
    means, variances = [], []
    for chunk in np.array_split(points, max(1, num_samples // 20000)):
        mean, variance = reference.latent(chunk)
        means.append(mean)
        variances.append(variance)
    means, variances = np.concatenate(means), np.concatenate(variances)
    centred = means - means.mean(0)
    products = centred[:, :, None] * centred[:, None, :]
    if model_variance:
        dim_e = means.shape[1]
        products[:, np.arange(dim_e), np.arange(dim_e)] += variances
    cross = (points - mu)[:, :, None] * centred[:, None, :]
    root_n = np.sqrt(num_samples)
    return {
        "M": (means.mean(0), means.std(0) / root_n),
        "S": (products.mean(0), products.std(0) / root_n),
        "C": (cross.mean(0), cross.std(0) / root_n),
    }


def assert_matches_monte_carlo(exact, sampled):
    for name, value in zip("MSC", exact, strict=True):
        estimate, error = sampled[name]
        tolerance = np.maximum(0.01 * np.abs(value), 4.0 * error)
        assert np.all(np.abs(value - estimate) <= tolerance), (name, value, estimate, error)


@pytest.mark.parametrize("model_variance", [True, False])
def test_moments_match_monte_carlo_low_dimension(model_variance):
    rng = np.random.default_rng(10)
    model, reference = random_model(rng, 60, 3, 2)
    mu = np.array([0.3, -0.5, 0.2])
    sigma = correlated_covariance(rng, 3, 0.8, 0.9)
    exact = gp.moment_match(model, mu, sigma, model_variance=model_variance)
    sampled = monte_carlo_moments(reference, mu, sigma, 200_000, 11, model_variance)
    assert_matches_monte_carlo(exact, sampled)


@pytest.mark.parametrize("model_variance", [True, False])
def test_moments_match_monte_carlo_ten_inputs_four_targets(model_variance):
    rng = np.random.default_rng(12)
    model, reference = random_model(rng, 50, 10, 4, lengthscale_range=(1.5, 3.0))
    mu = 0.3 * rng.normal(size=10)
    sigma = correlated_covariance(rng, 10, 0.7, 0.95)
    assert np.linalg.cond(sigma) > 100
    exact = gp.moment_match(model, mu, sigma, model_variance=model_variance)
    sampled = monte_carlo_moments(reference, mu, sigma, 200_000, 13, model_variance)
    assert_matches_monte_carlo(exact, sampled)
    # The input is uncertain enough that the targets covary.
    covariance = exact[1]
    correlation = covariance / np.sqrt(np.outer(np.diag(covariance), np.diag(covariance)))
    assert np.max(np.abs(correlation - np.eye(4))) > 0.1


def test_moments_of_a_fitted_model_match_monte_carlo():
    rng = np.random.default_rng(14)
    inputs = rng.uniform(-2.0, 2.0, size=(80, 2))
    targets = np.stack([np.sin(2 * inputs[:, 0]) * inputs[:, 1], np.cos(inputs.sum(1))], 1)
    model = gp.fit(inputs + 0.0, targets + 0.05 * rng.normal(size=targets.shape), seed=0)
    reference = NumpyGP(model.inputs, model.targets, model.hyperparameters)
    mu, sigma = np.array([0.4, -0.3]), np.array([[0.5, 0.3], [0.3, 0.4]])
    exact = gp.moment_match(model, mu, sigma)
    assert_matches_monte_carlo(exact, monte_carlo_moments(reference, mu, sigma, 200_000, 15))


def test_moments_match_gauss_hermite_quadrature_to_high_accuracy():
    rng = np.random.default_rng(16)
    model, reference = random_model(rng, 40, 2, 3)
    mu = np.array([0.2, -0.4])
    sigma = np.array([[0.6, -0.35], [-0.35, 0.4]])
    nodes, node_weights = np.polynomial.hermite.hermgauss(60)
    grid = np.stack(np.meshgrid(nodes, nodes, indexing="ij"), -1).reshape(-1, 2)
    weights = np.outer(node_weights, node_weights).ravel() / np.pi
    points = mu + np.sqrt(2.0) * grid @ np.linalg.cholesky(sigma).T
    means, variances = reference.latent(points)
    quad_mean = weights @ means
    centred = means - quad_mean
    quad_cov = np.einsum("s,sa,sb->ab", weights, centred, centred) + np.diag(weights @ variances)
    quad_cross = np.einsum("s,sd,sa->da", weights, points - mu, centred)
    mean, covariance, input_output = gp.moment_match(model, mu, sigma)
    scale = np.sqrt(np.diag(quad_cov))
    np.testing.assert_allclose(mean, quad_mean, rtol=0, atol=1e-9 * scale.max())
    np.testing.assert_allclose(covariance, quad_cov, rtol=0, atol=1e-9 * scale.max() ** 2)
    np.testing.assert_allclose(input_output, quad_cross, rtol=0, atol=1e-9 * scale.max())
    assert np.array_equal(covariance, covariance.T)
    assert np.all(np.linalg.eigvalsh(covariance) > 0)


def test_zero_input_covariance_equals_point_prediction():
    rng = np.random.default_rng(17)
    model, _ = random_model(rng, 45, 4, 3)
    for point in rng.normal(size=(3, 4)):
        mean, covariance, input_output = gp.moment_match(model, point, np.zeros((4, 4)))
        predicted_mean, predicted_variance = model.predict(point[None])
        np.testing.assert_allclose(mean, predicted_mean[0], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(np.diag(covariance), predicted_variance[0], atol=1e-12)
        np.testing.assert_allclose(covariance - np.diag(np.diag(covariance)), 0.0, atol=1e-12)
        assert np.all(input_output == 0.0)


def _weighted_moments(pred, mu, sigma, weights, model_variance):
    mean, covariance, input_output = gp.moment_match_core(
        pred, mu, sigma, model_variance=model_variance
    )
    return (
        jnp.sum(weights[0] * mean)
        + jnp.sum(weights[1] * covariance)
        + jnp.sum(weights[2] * input_output)
    )


@pytest.mark.parametrize("model_variance", [True, False])
def test_gradients_match_central_differences(model_variance):
    rng = np.random.default_rng(18)
    model, _ = random_model(rng, 30, 3, 3)
    pred = model.predictive(pad_to=30)
    mu = jnp.asarray([0.2, -0.1, 0.4])
    sigma = jnp.asarray(correlated_covariance(rng, 3, 0.6, 0.7))
    weights = (rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(size=(3, 3)))

    def objective(pred, mu, sigma):
        return _weighted_moments(pred, mu, sigma, weights, model_variance)

    value_and_grad = jax.jit(jax.value_and_grad(objective, argnums=(0, 1, 2)))
    _, grads = value_and_grad(pred, mu, sigma)
    arguments = (pred, mu, sigma)

    def directional_check(position, field, direction):
        def shifted(step):
            moved = list(arguments)
            if field is None:
                moved[position] = arguments[position] + step * direction
            else:
                value = getattr(pred, field) + step * direction
                moved[position] = pred._replace(**{field: value})
            return float(value_and_grad(*moved)[0])

        step = 1e-4
        numeric = 8 * (shifted(step) - shifted(-step)) - (shifted(2 * step) - shifted(-2 * step))
        numeric /= 12 * step
        grad = grads[position] if field is None else getattr(grads[position], field)
        analytic = float(jnp.sum(grad * direction))
        assert abs(analytic - numeric) <= 1e-6 * abs(numeric), (field, analytic, numeric)

    directional_check(1, None, jnp.asarray(rng.normal(size=3)))
    # Differentiated with respect to mu and Sigma alone (the policy objective's case: the pair
    # sums then skip the products that only the points' gradient needs), the same gradients.
    only_input = jax.jit(jax.grad(objective, argnums=(1, 2)))(pred, mu, sigma)
    for alone, together in zip(only_input, grads[1:], strict=True):
        np.testing.assert_allclose(alone, together, rtol=1e-10, atol=1e-13)
    symmetric = rng.normal(size=(3, 3))
    directional_check(2, None, jnp.asarray(0.1 * (symmetric + symmetric.T)))
    for field in pred._fields:
        if field == "inv_gram" and not model_variance:
            assert np.all(np.asarray(grads[0].inv_gram) == 0.0)
            continue
        direction = rng.normal(size=getattr(pred, field).shape)
        if field == "inv_gram":
            direction = direction + np.swapaxes(direction, -1, -2)
        directional_check(0, field, jnp.asarray(direction))
