"""Comparisons collected from people: the answers file, the scorer that picks the next pair,
the labelling session behind ``rank3dgan label``, a simulated labeller and the aggregation that
turns answers into a dataset's training pairs (``rank3dgan pairs add``)."""

from rank3dgan.labels.answers import ANSWERS, Answers, AnswersError, AnswersFile, read_answers
from rank3dgan.labels.session import LabelError, LabelSession
from rank3dgan.labels.simulate import SimulatedLabeller, hidden_values

__all__ = [
    "ANSWERS",
    "Answers",
    "AnswersError",
    "AnswersFile",
    "LabelError",
    "LabelSession",
    "SimulatedLabeller",
    "hidden_values",
    "read_answers",
]
