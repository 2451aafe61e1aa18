"""Verified LMI designs: Theorem 1, Theorem 2 and Algorithm 1."""

from .certify_gain import certify_feedback
from .linear import design_linear_feedback
from .offline import design_offline_table
from .quality import DesignCoverage, design_coverage
from .result import FeedbackDesign
from .terminal import design_terminal_region

__all__ = [
    "DesignCoverage",
    "FeedbackDesign",
    "design_coverage",
    "certify_feedback",
    "design_linear_feedback",
    "design_offline_table",
    "design_terminal_region",
]
