"""Evaluation (docs/evaluation.md): the chart FCN, FID/KID, ranking, control, distribution metrics.

Every metric is a small registered function returning a dict (:mod:`.registry`); `evaluate`
runs them all on one checkpoint.
"""

from rank3dgan.evaluation.evaluate import EvalConfig, evaluate
from rank3dgan.evaluation.fcn import (
    ChartFCN,
    ChartFeatureNet,
    FCNConfig,
    FCNTrainConfig,
    chart_pixel_labels,
    load_fcn,
    train_fcn,
)
from rank3dgan.evaluation.registry import (
    EvaluationError,
    calc_metric,
    get_metric,
    is_valid_metric,
    list_metrics,
    register_metric,
)

__all__ = [
    "ChartFCN",
    "ChartFeatureNet",
    "EvalConfig",
    "EvaluationError",
    "FCNConfig",
    "FCNTrainConfig",
    "calc_metric",
    "chart_pixel_labels",
    "evaluate",
    "get_metric",
    "is_valid_metric",
    "list_metrics",
    "load_fcn",
    "register_metric",
    "train_fcn",
]
