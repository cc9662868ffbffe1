"""The paper's reproduction: Fig. 6-8, Table 3 re-tuned, claims, report."""

from .claims import Claim, judge_claims
from .run import TARGET_E_MSE_MM2, Reproduction, reproduce

__all__ = ["Claim", "Reproduction", "TARGET_E_MSE_MM2", "judge_claims", "reproduce"]
