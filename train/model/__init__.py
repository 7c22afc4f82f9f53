"""The policy: configuration (`spec.py`) and modeling (`policy.py`) and its parts."""

from train.model.policy import Batch, Features, SCEPolicy
from train.model.spec import PolicySpec

__all__ = ["Batch", "Features", "PolicySpec", "SCEPolicy"]
