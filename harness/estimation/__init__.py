"""Failure probabilities by rare-event simulation, with confidence bounds.

``estimate_probability(limit_state, marginals, method=, budget=, confidence=, seed=)`` on any
limit state (failure where the margin <= 0) over independent continuous marginals, by plain
Monte Carlo ("mc", Clopper-Pearson), subset simulation ("subset", Au & Beck 2001) or cross-entropy
importance sampling ("cross-entropy", Rubinstein & Kroese 2004). Each method is an ask/tell
driver (``make_driver``) so batches can be evaluated elsewhere; ``MonteCarloDriver.decide`` is
an anytime-valid sequential test for a target probability.
"""

from .api import METHODS, MonteCarloDriver, estimate_probability, make_driver
from .driver import Batch, EstimationDriver
from .monte_carlo import clopper_pearson, confidence_sequence, sequential_decision
from .results import CrossEntropyIteration, Decision, EstimationResult, FailureSamples, SubsetLevel
from .transform import StandardNormalTransform

__all__ = [
    "METHODS",
    "Batch",
    "CrossEntropyIteration",
    "Decision",
    "EstimationDriver",
    "EstimationResult",
    "FailureSamples",
    "MonteCarloDriver",
    "StandardNormalTransform",
    "SubsetLevel",
    "clopper_pearson",
    "confidence_sequence",
    "estimate_probability",
    "make_driver",
    "sequential_decision",
]
