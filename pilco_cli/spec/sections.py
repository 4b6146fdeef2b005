"""The sections of a task file other than the system: control, start state, cost, horizon,
policy, random rollouts, GP model, optimiser and evaluation.

Each section validates what it can on its own; checks that need the system's state dimension or
``dt`` are made by :class:`pilco_cli.spec.task.Task`.
"""

from __future__ import annotations

import itertools
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_serializer, model_validator

from pilco_cli.catalog import StateLayout
from pilco_cli.spec._base import (
    BasisCount,
    FieldError,
    GPPointCount,
    GrowthFactor,
    IterationCount,
    NonNegativeNumber,
    Number,
    OptionalIterationCount,
    PositiveNumber,
    RestartCount,
    SpecModel,
    SplitComponentCount,
    TestRolloutCount,
    Text,
    TrialCount,
    spec_field,
)

SYMMETRY_TOLERANCE = 1e-12  # relative to the largest entry of the covariance


class ControlSpec(SpecModel):
    """How control decisions reach the system (report eq. 3.9 squashing, eq. 3.39 hold)."""

    hold: Literal["zero_order", "first_order"] = spec_field(
        "zero_order",
        description="Continuous-time control signal between decisions: 'zero_order' holds "
        "u_t for dt; 'first_order' interpolates linearly from u_{t-1} to u_t (eq. 3.39).",
    )
    u_max: tuple[PositiveNumber, ...] = spec_field(
        description="Control limit per actuator, actions lie in [-u_max, u_max] (sine "
        "squashing, eq. 3.9); one entry per actuator in the system's actuator order "
        "(unicycle: turntable, wheel; pendubot 'both': inner, outer). Required, unless every "
        "actuator states a limit of its own (a plug-in's may): those limits are then the "
        "default, and no entry may exceed its actuator's limit.",
        unit="N or N m",
        min_length=1,
    )
    delay: NonNegativeNumber = spec_field(
        0.0,
        description="Actuation delay: each decision u_t reaches the system this long into its "
        "interval, the previous decision acting until then (an amplifier and motor; u_{-1} = "
        "0). Shorter than dt; zero-order hold and a system the tool simulates continuously "
        "only. The learned model is not told: it sees the delay as part of the dynamics.",
        unit="s",
    )


class CovarianceSpec(SpecModel):
    """A covariance matrix written as ``{diagonal: [...]}`` or ``{full: [[...], ...]}``."""

    diagonal: tuple[PositiveNumber, ...] | None = spec_field(
        None,
        description="Variances of a diagonal covariance (give this or 'full').",
        unit="state unit^2",
    )
    full: tuple[tuple[Number, ...], ...] | None = spec_field(
        None,
        description="Full covariance matrix, rows of the same length, symmetric positive "
        "definite (give this or 'diagonal').",
        unit="state unit^2",
    )

    @model_validator(mode="after")
    def _one_form_symmetric_positive_definite(self) -> CovarianceSpec:
        if (self.diagonal is None) == (self.full is None):
            raise FieldError("", "give exactly one of 'diagonal' or 'full'")
        if self.full is not None:
            rows = self.full
            if any(len(row) != len(rows) for row in rows):
                raise FieldError("full", f"must be a square matrix ({len(rows)} rows)")
            matrix = np.array(rows, dtype=float)
            scale = float(np.max(np.abs(matrix))) if matrix.size else 0.0
            if not np.allclose(matrix, matrix.T, rtol=0.0, atol=SYMMETRY_TOLERANCE * scale):
                raise FieldError("full", "is not symmetric")
            try:
                np.linalg.cholesky(matrix)
            except np.linalg.LinAlgError:
                raise FieldError("full", "is not positive definite") from None
        return self

    @property
    def dim(self) -> int:
        """Number of rows (the dimension of the distribution)."""
        return len(self.diagonal if self.diagonal is not None else self.full or ())

    def matrix(self) -> np.ndarray:
        """The covariance as a (dim, dim) float64 array."""
        if self.diagonal is not None:
            return np.diag(np.array(self.diagonal, dtype=float))
        return np.array(self.full, dtype=float)

    @model_serializer(mode="wrap")
    def _only_the_given_form(self, handler: Any) -> dict[str, Any]:
        return {key: value for key, value in handler(self).items() if value is not None}


class StartStage(SpecModel):
    """One narrower start distribution of a continuation (section 3.7.1, position-independent
    controller): learning starts from it and moves on once success is predicted."""

    name: Text = spec_field(
        description="Name of the stage (`pilco evaluate --start NAME` tests from it).",
        pattern=r"^[A-Za-z0-9_.-]{1,40}$",
    )
    mean: tuple[Number, ...] | None = spec_field(
        None,
        description="Mean of the stage's start state; default: initial_state.mean.",
        unit="state units (m, m/s, rad, rad/s)",
    )
    covariance: CovarianceSpec = spec_field(
        description="Covariance of the stage's start state, symmetric positive definite.",
        unit="state unit^2",
    )


class InitialStateSpec(SpecModel):
    """Gaussian distribution p(x_0) = N(mean, covariance) of the start state (Algorithm 2)."""

    mean: tuple[Number, ...] = spec_field(
        description="Mean mu_0 of the start state, one entry per state in the system's order.",
        unit="state units (m, m/s, rad, rad/s)",
    )
    covariance: CovarianceSpec = spec_field(
        description="Covariance Sigma_0 of the start state, symmetric positive definite.",
        unit="state unit^2",
    )
    continuation: tuple[StartStage, ...] = spec_field(
        (),
        description="Narrower start distributions to learn from first, in order (the report's "
        "continuation, section 3.7.1). Learning starts from the first; after a search that "
        "predicts success (expected cost at the horizon below horizon.grow_below, the test "
        "that also grows the horizon), the next search starts from the next stage, warm-started "
        "by the policy found, and after the last from mean and covariance above, the task's "
        "p(x_0), which the test rollouts use. The random rollouts start from the first stage, "
        "each trial from its search's. Default: none, p(x_0) throughout.",
        max_length=8,
    )

    def covariance_matrix(self) -> np.ndarray:
        """Sigma_0 as a float64 (D, D) array."""
        return self.covariance.matrix()

    def stages(self) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
        """The start distributions learning goes through, in order: (name, mean, covariance)
        of each continuation stage, then ("task", mu_0, Sigma_0)."""
        mean = np.asarray(self.mean, dtype=float)
        stages = [
            (stage.name, mean if stage.mean is None else np.asarray(stage.mean, dtype=float),
             stage.covariance.matrix())
            for stage in self.continuation
        ]  # fmt: skip
        return (*stages, ("task", mean, self.covariance_matrix()))


class _CostFields(SpecModel):
    kind: Literal["saturating", "quadratic"] = spec_field(description="Cost kind.")
    width: PositiveNumber = spec_field(
        description="Width 1/a of the cost on the distance d of the system's tip (or, for the "
        "unicycle, of its top) from the target; T^-1 = a^2 C^T C (eqs. 3.18-3.19, 3.28).",
        unit="m",
    )
    exploration: Number = spec_field(
        0.0,
        description="Exploration parameter b of the objective E[c] + b std[c] (eq. 3.25); b < 0 "
        "rewards uncertainty in the cost.",
    )
    target: tuple[Number | None, ...] = spec_field(
        description="Target state in the system's own coordinates, null for 'don't care' "
        "entries. Default: the upright target of the report's tables C.1-C.4.",
        unit="state units",
    )

    def target_values(self, layout: StateLayout) -> tuple[float | None, ...]:
        """The target per entry of ``layout`` (``None``: don't care)."""
        _check_length("cost.target", self.target, layout)
        return self.target


class SaturatingCost(_CostFields):
    """Saturating immediate cost c = 1 - exp(-a^2 d^2 / 2) (report eq. 3.18)."""

    kind: Literal["saturating"] = spec_field(description="Cost kind.")


class QuadraticCost(_CostFields):
    """Quadratic immediate cost c = a^2 d^2 (report eq. 3.28)."""

    kind: Literal["quadratic"] = spec_field(description="Cost kind.")


CostSpec = Annotated[SaturatingCost | QuadraticCost, Field(discriminator="kind")]


class HorizonSpec(SpecModel):
    """Prediction horizon T and its growth heuristic (Algorithm 2, lines 2 and 8-9)."""

    initial: PositiveNumber = spec_field(
        description="Initial prediction horizon T_init, a whole number of time steps.", unit="s"
    )
    max: PositiveNumber = spec_field(
        description="Maximum prediction horizon T_max >= T_init, a whole number of time steps.",
        unit="s",
    )
    growth: GrowthFactor = spec_field(
        1.25,
        description="Factor applied to T when the predicted cost at T is below grow_below "
        "(line 9); the grown horizon is rounded up to whole steps and capped at max.",
    )
    grow_below: PositiveNumber = spec_field(
        0.2, description="Expected immediate cost at the horizon below which T grows (line 8)."
    )


class RbfPolicy(SpecModel):
    """RBF network squashed through the sine (report eq. 3.10)."""

    kind: Literal["rbf"] = spec_field(description="Policy kind.")
    basis_functions: BasisCount = spec_field(
        description="Number N of Gaussian basis functions (pseudo-training points)."
    )
    signal_std: PositiveNumber = spec_field(
        1.0,
        description="Signal standard deviation (kernel amplitude) of the RBF network, fixed "
        "during the policy search.",
    )
    noise_std: PositiveNumber = spec_field(
        0.01,
        description="Noise standard deviation sigma_pi of the pseudo-targets, fixed during the "
        "policy search; keeps the network's Gram matrix well conditioned.",
    )
    centre_variance: PositiveNumber | None = spec_field(
        None,
        description="Variance of the isotropic Gaussian around the mean policy input at x0 from "
        "which the initial centres are drawn (footnote 20 of section 3.7 gives 0.1); unset: the "
        "distribution of the policy input under p(x0) itself.",
        unit="policy input unit^2",
    )

    def fixed_settings(self) -> dict[str, float]:
        """Keyword arguments of :class:`pilco_cli.policies.PolicyConfig` besides ``u_max``."""
        return {"signal_std": self.signal_std, "noise_std": self.noise_std}


class LinearPolicy(SpecModel):
    """Linear policy Psi x + nu squashed through the sine (report eq. 3.9)."""

    kind: Literal["linear"] = spec_field(description="Policy kind.")

    def fixed_settings(self) -> dict[str, float]:
        """Keyword arguments of :class:`pilco_cli.policies.PolicyConfig` besides ``u_max``."""
        return {}


PolicySpec = Annotated[RbfPolicy | LinearPolicy, Field(discriminator="kind")]


class RandomRolloutsSpec(SpecModel):
    """Initial experience: rollouts with actions uniform in [-u_max, u_max] (Algorithm 2 line 3)."""

    count: TrialCount = spec_field(1, description="Number J of random rollouts.")
    duration: PositiveNumber = spec_field(
        description="Length of each random rollout (shorter if an abort limit is hit), a whole "
        "number of time steps.",
        unit="s",
    )


class SparseSpec(SpecModel):
    """When and how the dynamics GP switches to the sparse approximation (section 3.8.1)."""

    inducing_points: GPPointCount = spec_field(
        250, description="Number of inducing (pseudo-) inputs of the sparse GP."
    )
    threshold: GPPointCount = spec_field(
        250,
        description="Training-set size above which the sparse GP is used (section 3.8.1: 250); "
        "at least inducing_points.",
    )
    location_iterations: OptionalIterationCount = spec_field(
        100,
        description="L-BFGS-B iterations on the inducing inputs' locations after Algorithm 5's "
        "swaps, the full GP's hyperparameters fixed (section 3.8.1: the report optimises the "
        "locations). 0: the swaps alone, so that the inducing inputs stay training inputs: "
        "the moved locations can buy the FITC likelihood tens of nats beyond what any subset "
        "of the data gives, through its input-dependent noise, and predict a policy far worse "
        "than the full GP with the same hyperparameters does (benchmarks/notes/fitc.md).",
    )

    @model_validator(mode="after")
    def _fewer_inducing_points_than_data(self) -> SparseSpec:
        if self.inducing_points > self.threshold:
            raise FieldError(
                "inducing_points",
                f"{self.inducing_points} exceeds threshold ({self.threshold}): the sparse GP "
                "would have more inducing points than data points",
            )
        return self


class ModelSpec(SpecModel):
    """Settings of the GP dynamics model (sections 2.2.4 and 3.3)."""

    learned_state: tuple[Text, ...] = spec_field(
        description="Names of the state entries the GP models and the policy sees, in the "
        "system's order. Default: all (the unicycle drops x and y: the report's 10-D state).",
        min_length=1,
    )
    noise_std_floor: PositiveNumber = spec_field(
        1e-4,
        description="Lower bound on each GP's noise standard deviation.",
        unit="target units",
    )
    max_signal_to_noise: PositiveNumber = spec_field(
        500.0,
        description="Signal-to-noise ratio (signal std / noise std) near which a barrier "
        "penalises the GP's marginal likelihood.",
    )
    max_length_scale_ratio: PositiveNumber = spec_field(
        100.0,
        description="Length-scale, in standard deviations of the training input, near which a "
        "barrier penalises the GP's marginal likelihood.",
    )
    sparse: SparseSpec = spec_field(SparseSpec(), description="Sparse GP settings (section 3.8.1).")
    predictive_variance: Literal["gp", "zero"] = spec_field(
        "gp",
        description="The model's own uncertainty in long-term predictions: `gp`, the GP's "
        "predictive variance (eq. 2.26); `zero`, none, which makes the model the report's "
        "deterministic 'non-parametric RBF network' (section 3.7.1): it propagates only the "
        "uncertainty of its inputs.",
    )
    added_variance: tuple[NonNegativeNumber, ...] | None = spec_field(
        None,
        description="A constant added to the predicted variance of each learned state entry's "
        "change at every step, one per model.learned_state entry: the report's healing of the "
        "deterministic model (section 3.7.1). Default: none.",
        unit="state unit^2",
    )

    def fit_options(self) -> dict[str, float]:
        """Keyword arguments of :func:`pilco_cli.gp.fit` set by the task."""
        return {
            "noise_floor": self.noise_std_floor,
            "max_signal_to_noise": self.max_signal_to_noise,
            "max_lengthscale_ratio": self.max_length_scale_ratio,
        }


class OptimizerSpec(SpecModel):
    """Iteration budgets of the two optimisations (not given by the report)."""

    gp_iterations: IterationCount = spec_field(
        300, description="Maximum iterations of each GP hyper-parameter fit."
    )
    policy_iterations: IterationCount = spec_field(
        150,
        description="Maximum L-BFGS-B iterations of each policy search (Algorithm 2 line 6); "
        "a search also stops after twice as many objective evaluations.",
    )
    policy_restarts: RestartCount = spec_field(
        0,
        description="Extra policy searches per iteration from fresh random parameters, run "
        "while the previous search has not predicted success at its horizon (and within "
        "restart_patience); the best result is kept.",
    )
    restart_centres: Literal["initial", "visited"] = spec_field(
        "initial",
        description="Where the RBF centres of the fresh restarts come from. 'initial': as the "
        "first policy's (footnote 20: the policy input under p(x_0), or policy.centre_variance). "
        "'visited': the policy inputs of the states measured on the system so far (every "
        "rollout's, drawn uniformly), so that a fresh start can act where the trials went: a "
        "search stuck on a policy that swings the cart-pole's pendulum over the top and keeps it "
        "rotating is left by such a start, not by one centred on the hanging start "
        "(benchmarks/notes/cartpole-spin-trap.md). RBF policies only.",
    )
    restarts_until: Literal["cost_below", "predicted_success"] = spec_field(
        "cost_below",
        description="When the fresh restarts stop. 'cost_below': once a search's expected cost "
        "at its horizon is below horizon.grow_below. 'predicted_success': only once its 2-sigma "
        "error bar is also at most stopping.error_bar: a policy can pass the target at the "
        "horizon on its way elsewhere (the spinning pendulum), with a low expected cost there "
        "and a wide error bar.",
    )
    restart_patience: TrialCount | None = spec_field(
        None,
        description="Stop the fresh restarts once the warm start has won this many searches "
        "in a row (null: only a predicted success stops them).",
    )
    start_spread: PositiveNumber = spec_field(
        1.0,
        description="Factor on the standard deviations of p(x_0) in the policy search's "
        "objective only (before start_split splits it): above 1 the policy is trained on starts "
        "further in the tails than the system draws. The trials, the test rollouts and every "
        "prediction (horizon growth, the stored prediction, V predicted) keep p(x_0) itself.",
    )
    start_spread_from: Literal["first_search", "predicted_success"] = spec_field(
        "first_search",
        description="When start_spread takes effect. 'first_search': in every search. "
        "'predicted_success': the searches optimise on p(x_0) itself until one predicts "
        "success at the maximum horizon (expected cost at the horizon below "
        "horizon.grow_below, 2-sigma error bar at most stopping.error_bar); that search then "
        "continues from "
        "its policy with the spread (same model, no extra trial). If the continued policy "
        "still predicts success on p(x_0), it is kept and every later search uses the spread; "
        "otherwise the search keeps its policy and the next search tries again (the stopping "
        "rule counts only searches with the spread). A wide start "
        "can hide the swing-up from the first searches; this finds it first, then makes it "
        "robust.",
    )
    start_split: tuple[Text, ...] = spec_field(
        (),
        description="State entries along which the policy search represents p(x_0) by a "
        "Gaussian mixture with the same mean and covariance: start_split_components per entry "
        "(two by default: at mean +- sigma/sqrt(2) with that entry's variance halved; 2^k for "
        "k entries), each "
        "propagated by moment matching, objective (3.25) averaged; evaluated in two threads. "
        "Empty: the report's single Gaussian.",
    )
    start_split_components: SplitComponentCount = spec_field(
        2,
        description="Components K per entry of start_split: K equal-weight components along "
        "the entry, evenly spaced, each with 1/K of its variance, the mixture's mean and "
        "covariance those of p(x_0) (K^k in all for k entries). More represent a wide p(x_0) "
        "along which the policy acts differently (the position-independent cart-pole's cart "
        "position) more finely, at K times the cost of an objective evaluation per entry.",
    )


class StoppingSpec(SpecModel):
    """When a run ends before its last policy search: once the task is learned, judged from what
    a real system gives (the model's predictions and the trials), never from test rollouts."""

    successful_trials: TrialCount | None = spec_field(
        None,
        description="End the run after the trial of a policy search once this many searches in "
        "a row each ran at the maximum horizon (from the last start distribution), predicted "
        "success there (expected cost at the horizon below horizon.grow_below, 2-sigma error "
        "bar at most stopping.error_bar) and had a trial on the system that succeeded by its "
        "last measured "
        "state (not aborted; within evaluation.success_distance where the task has one); "
        "policy_searches is then the upper bound. Needs evaluation.success_distance or an "
        "evaluation.abort. null: every policy search runs.",
    )
    hold_policy: bool = spec_field(
        False,
        description="While the rule counts successful trials, keep the policy that began the "
        "count: the searches after it refit the model and predict, but do not optimise, so "
        "that the k trials test one policy (k starts from p(x_0)) and a policy that works is "
        "not traded for one the model is wrong about. A failed trial ends the count and the "
        "next search optimises again. Needs successful_trials.",
    )
    predicted_through_test: bool = spec_field(
        False,
        description="Also require of each counted search that its policy, predicted by its "
        "model from p(x_0) over the test's duration (evaluation.duration), ends in success "
        "there too (expected cost below horizon.grow_below, 2-sigma error bar at most "
        "stopping.error_bar): a "
        "policy searched over a horizon shorter than the test can hold the target at T and "
        "drift away after it. Costs one longer prediction per search.",
    )
    error_bar: PositiveNumber = spec_field(
        0.05,
        description="The largest 2-sigma error bar of the expected cost at the end of a "
        "prediction that counts as negligible, wherever a prediction must succeed (with its "
        "expected cost below horizon.grow_below): the report's 'learned after' (Fig. 3.16), "
        "this rule, predicted_through_test and optimizer.start_spread_from: predicted_success. "
        "The default suits a cost width of the target's size; a cost narrower than the "
        "spread the model predicts at the target (the hardware cart-pole's 7 cm) needs a larger "
        "bar.",
    )


class EvaluationSpec(SpecModel):
    """Test of a learned policy: independent rollouts from p(x_0) (Algorithm 3)."""

    rollouts: TestRolloutCount = spec_field(1000, description="Number of test rollouts.")
    duration: PositiveNumber = spec_field(
        description="Length of each test rollout, a whole number of time steps.", unit="s"
    )
    distance_bins: tuple[PositiveNumber, ...] = spec_field(
        description="Increasing edges of the distance histogram (figs. 3.14, 3.25, 3.30, 3.35), "
        "distance d of eqs. 3.35, 3.40, 3.44, 3.47.",
        unit="m",
        min_length=1,
    )
    success_distance: PositiveNumber | None = spec_field(
        None,
        description="A rollout succeeds when d <= success_distance at its end; null: success "
        "means neither failed nor aborted.",
        unit="m",
    )
    failure_distance: PositiveNumber | None = spec_field(
        None,
        description="A rollout fails when d > failure_distance at its end or when it is "
        "aborted; null: only an abort is a failure.",
        unit="m",
    )
    abort: dict[Text, PositiveNumber] = spec_field(
        default_factory=dict,
        description="State name -> limit: a rollout on the system (random, learning or test) "
        "stops when |state| exceeds its limit, keeping the data so far (unicycle: theta and "
        "psi_f at pi/3).",
        unit="state units",
    )

    @property
    def defines_success(self) -> bool:
        """Whether a rollout can succeed: by a success distance, or, without one, by not being
        aborted (the unicycle, Table 3.12)."""
        return self.success_distance is not None or bool(self.abort)

    def abort_limits(self, layout: StateLayout) -> tuple[tuple[int, float], ...]:
        """``(index into layout, limit)`` of each abort condition, in the layout's order."""
        unknown = sorted(set(self.abort) - set(layout.state_names))
        if unknown:
            raise ValueError(f"abort names {unknown} are not states of {layout.state_names}")
        return tuple(
            (layout.index(name), self.abort[name])
            for name in layout.state_names
            if name in self.abort
        )

    @model_validator(mode="after")
    def _ordered_distances(self) -> EvaluationSpec:
        bins = self.distance_bins
        if any(upper <= lower for lower, upper in itertools.pairwise(bins)):
            raise FieldError("distance_bins", f"must be strictly increasing, got {list(bins)}")
        success, failure = self.success_distance, self.failure_distance
        if success is not None and failure is not None and success > failure:
            raise FieldError(
                "success_distance", f"{success:g} m exceeds failure_distance ({failure:g} m)"
            )
        return self


def _check_length(field: str, vector: tuple[Any, ...], layout: StateLayout) -> None:
    if len(vector) != layout.state_dim:
        raise ValueError(f"{field} has {len(vector)} entries, the layout {layout.state_dim}")


__all__ = [
    "ControlSpec",
    "CostSpec",
    "CovarianceSpec",
    "EvaluationSpec",
    "HorizonSpec",
    "InitialStateSpec",
    "LinearPolicy",
    "ModelSpec",
    "OptimizerSpec",
    "PolicySpec",
    "QuadraticCost",
    "RandomRolloutsSpec",
    "RbfPolicy",
    "SaturatingCost",
    "SparseSpec",
]
