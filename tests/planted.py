"""A planted linear shape space with known attribute gradients, shared by the baseline tests."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np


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
