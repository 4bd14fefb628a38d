"""Registry of evaluation metrics (stylegan2-ada ``metrics/metric_main.py`` style).

Every metric is a small function that returns a dict of JSON-able numbers. Registering it by
name lets ``evaluate`` and the training loop run metrics by name and log them as JSON lines:

    @register_metric
    def frechet(features_a, features_b) -> dict: ...

    calc_metric("frechet", features_a=a, features_b=b)  # {"metric": "frechet", ...}
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

MetricFn = Callable[..., dict[str, Any]]

_METRICS: dict[str, MetricFn] = {}


class EvaluationError(ValueError):
    """An evaluation request that cannot run as given; the message names the fix."""


def register_metric(fn: MetricFn) -> MetricFn:
    """Register ``fn`` under its own name (decorator); returns ``fn`` unchanged."""
    if not callable(fn):
        raise TypeError(f"a metric must be callable, got {fn!r}")
    _METRICS[fn.__name__] = fn
    return fn


def is_valid_metric(name: str) -> bool:
    """Whether ``name`` is a registered metric."""
    return name in _METRICS


def list_metrics() -> list[str]:
    """Names of the registered metrics, sorted."""
    return sorted(_METRICS)


def get_metric(name: str) -> MetricFn:
    """The metric function called ``name``.

    Raises:
        EvaluationError: unknown name (the message lists the known ones).
    """
    if name not in _METRICS:
        raise EvaluationError(f"unknown metric {name!r}; known: {', '.join(list_metrics())}")
    return _METRICS[name]


def calc_metric(name: str, **kwargs: Any) -> dict[str, Any]:
    """Run one registered metric.

    Args:
        name: a registered metric.
        **kwargs: the metric's arguments.

    Returns:
        ``{"metric": name, "seconds": ..., **results}``.
    """
    fn = get_metric(name)
    start = time.perf_counter()
    results = fn(**kwargs)
    return {"metric": name, "seconds": time.perf_counter() - start, **results}
