"""Data layer: mesh sources, pairwise comparisons and the dataset directory (docs/training.md)."""

from rank3dgan.data.dataset import Dataset, load_dataset
from rank3dgan.data.errors import DatasetError, DatasetWarning, SourceError
from rank3dgan.data.pairs import Pairs
from rank3dgan.data.prepare import prepare_dataset, summary
from rank3dgan.data.registry import get_source, source_names
from rank3dgan.data.source import MeshSource, Structure, Template

__all__ = [
    "Dataset",
    "DatasetError",
    "DatasetWarning",
    "MeshSource",
    "Pairs",
    "SourceError",
    "Structure",
    "Template",
    "get_source",
    "load_dataset",
    "prepare_dataset",
    "source_names",
    "summary",
]
