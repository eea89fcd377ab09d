"""Shared pytest configuration: hypothesis profiles and small chain fixtures."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# Deterministic in CI (same examples every run), no per-example deadline (first calls pay
# for lazy imports), and a bounded number of examples so the suite stays fast.
settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "dev",
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", deadline=None, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))
