"""Default settings of the report and leaderboard: significance, confidence, metric pools, figure formats.

A module with no dependencies, so that ``bench`` can build its command line (whose option
defaults these are) without importing the analysis and plotting stack (scipy, matplotlib).
"""

from __future__ import annotations

ALPHA = 0.05
"""Significance level of every test."""
CONFIDENCE = 0.95
"""Level of the confidence band around the mean max-fitness curve (Student t over runs)."""
DIVERSITY_TOP_PERCENTS: tuple[float, ...] = (10.0, 5.0)
"""The paper's k for the top-k % pool of the diversity metric."""
REACH_FRACTIONS: tuple[float, ...] = (0.5, 0.75, 0.9)
"""Default fractions of the best known fitness for the evaluations-to-reach metric (1.0 is reached by
the one run that found the best design, so it ranks little)."""
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg")
"""Default file formats of the paper figures."""
SUPPORTED_FIGURE_FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
"""File formats the paper figures can be written in."""
