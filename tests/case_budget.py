"""Shared hypothesis budget for the property and fuzz tests.

Example counts scale with the ``ILLUMINV_HYPOTHESIS_SCALE`` environment variable (default 1); runs are
derandomised and unbounded in time so CI is reproducible. Each module counts the cases it ran and, when
``ILLUMINV_CASE_LOG`` names a file, appends the counts to it.
"""

from __future__ import annotations

import os
import threading
from collections import Counter

import pytest
from hypothesis import HealthCheck, settings

_SCALE = float(os.environ.get("ILLUMINV_HYPOTHESIS_SCALE", "1"))


def budget(n: int, *extra_health_checks: HealthCheck) -> settings:
    """Hypothesis settings running ``n`` examples (scaled), derandomised, with no deadline."""
    return settings(
        max_examples=max(1, int(n * _SCALE)),
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, *extra_health_checks],
    )


class CaseCounter:
    """Thread-safe per-test case counts of one test module."""

    def __init__(self, module: str) -> None:
        self.module = module
        self.cases: Counter[str] = Counter()
        self._lock = threading.Lock()

    def count(self, name: str) -> None:
        with self._lock:
            self.cases[name] += 1

    def report(self) -> None:
        """Append ``module::name count`` lines to the file named by ``ILLUMINV_CASE_LOG``, if set."""
        log = os.environ.get("ILLUMINV_CASE_LOG")
        if log:
            with open(log, "a", encoding="utf-8") as handle:
                handle.writelines(f"{self.module}::{name} {n}\n" for name, n in sorted(self.cases.items()))


def report_at_module_end(counter: CaseCounter):
    """An autouse, module-scoped fixture that calls ``counter.report()`` after the module's last test; bind it to a
    module-level name (``_report_cases = report_at_module_end(CASES)``) for pytest to collect it."""

    @pytest.fixture(scope="module", autouse=True)
    def _report_cases():
        yield
        counter.report()

    return _report_cases
