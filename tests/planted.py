"""Planted answers shared by tests: a linear shape space with known attribute gradients (the
baseline tests) and a trained model whose generator is replaced by a known function of
(z, r) (the planted sliders of the evaluation tests)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
from torch import nn

from rank3dgan.geometry.torch_ops import sample_charts
from rank3dgan.models import GeneratorOutput


def planted_dataset(n=400, dims=8, verts=30, pairs=2000, attributes=1, seed=0):
    """Meshes x = mean + P^T a with a ~ N(0, diag(s^2)) in a random orthonormal basis P, and
    attributes u_q . a, compared on random pairs without noise."""
    rng = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(rng.normal(size=(verts * 3, dims)))  # (3V, d) orthonormal columns
    scales = np.linspace(2.0, 0.5, dims)
    a = rng.normal(size=(n, dims)) * scales
    mean = rng.normal(size=verts * 3)
    x = mean + a @ basis.T
    u = rng.normal(size=(attributes, dims))
    attr = a @ u.T  # (n, A)
    i, j = rng.integers(0, n, size=(2, pairs))
    keep = i != j
    i, j = i[keep], j[keep]
    labels = (attr[i] > attr[j]).astype(np.int8)
    split = (rng.random(len(i)) < 0.2).astype(np.uint8)
    mesh_split = np.zeros(n, dtype=np.uint8)
    data = SimpleNamespace(
        path="planted",
        verts=x.reshape(n, verts, 3).astype(np.float32),
        faces=np.array([[0, 1, 2]], dtype=np.int64),
        template_verts=mean.reshape(verts, 3),
        mesh_split=mesh_split,
        attribute_names=tuple(f"a{q}" for q in range(attributes)),
        pairs=SimpleNamespace(i=i, j=j, labels=labels, split=split),
    )
    gradients = u @ basis.T  # (A, 3V): d attr / d x
    return data, gradients


class Planted(nn.Module):
    """G(z, r) = mesh(z, r) for a given function, with the charts the critic would see."""

    def __init__(self, model, mesh_fn):
        super().__init__()
        self.config = SimpleNamespace(output="basis", latent_dim=model.latent_dim)
        self.model, self.mesh_fn = model, mesh_fn

    def forward(self, z, r):
        verts = self.mesh_fn(z, r)  # (B, V, 3)
        raw = sample_charts(self.model.sampling, verts, self.model.chart_size)
        return GeneratorOutput(self.model.normalizer.normalize(raw), verts)


def planted_model(model, mesh_fn):
    """``model`` (a TrainedModel) with G(z, r) = mesh_fn(z, r) and no calibration."""
    return dataclasses.replace(model, generator=Planted(model, mesh_fn), calibration=None)
