"""Rank3DGAN: attribute-controlled 3D mesh generation from pairwise comparisons."""

__version__ = "0.1.0"
