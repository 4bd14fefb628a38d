"""Linear morphable models: ``pca-npz``, ``bfm2009`` (.mat) and ``bfm2017`` (.h5).

Sampled as the paper's appendix does: every coefficient from U(−3σ, 3σ); a ranked attribute is
a direction in coefficient space (by default one principal component, as the paper picked "the
component that exhibits a strong variation"), set to U(−3σ, −2σ) or U(2σ, 3σ).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rank3dgan.data.errors import DatasetError, SourceError
from rank3dgan.data.sampling import sample_ends
from rank3dgan.data.source import Samples, Structure, Template, check_attributes
from rank3dgan.data.user_structure import read_structure_json, structure_from_arrays

FREE_SIGMA = 3.0
END_SIGMA = (2.0, 3.0)


@dataclass(frozen=True)
class LinearModel:
    """verts = mean + sum_k alpha_k * basis_k, alpha in units of each component's σ."""

    mean: np.ndarray
    """(V, 3) float64 metres."""
    basis: np.ndarray
    """(K, V, 3) float64 metres per σ (the component times its standard deviation)."""
    faces: np.ndarray
    """(F, 3) int64."""
    directions: dict[str, np.ndarray]
    """Attribute name -> (K,) unit direction in coefficient space."""
    structure: Structure | None = None
    part_labels: np.ndarray | None = None


def _check(arr: np.ndarray, shape: tuple, where: str, key: str) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != shape:
        raise DatasetError(f"{where}: {key!r} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise DatasetError(f"{where}: {key!r} holds NaN or inf")
    return arr


def make_model(
    mean: np.ndarray,
    basis: np.ndarray,
    std: np.ndarray,
    faces: np.ndarray,
    where: str,
    n_components: int | None = None,
    scale: float = 1.0,
    names: tuple[str, ...] = (),
) -> LinearModel:
    """Validate raw arrays into a `LinearModel`.

    Args:
        mean: (V, 3) or (3V,) mean shape.
        basis: (K, V, 3) or (3V, K) unit-variance-free components (as stored in BFM/PCA files).
        std: (K,) standard deviation of each component.
        faces: (F, 3) int, 0-based.
        where: file name for error messages.
        n_components: keep the first K' components (the paper used 10 for bodies).
        scale: file units -> metres.
        names: component names (default ``pc0``, ``pc1``, ...).
    """
    mean = np.asarray(mean, dtype=np.float64)
    v = mean.size // 3
    mean = _check(mean.reshape(v, 3), (v, 3), where, "mean")
    basis = np.asarray(basis, dtype=np.float64)
    if basis.ndim == 2 and basis.shape[0] == 3 * v:
        basis = basis.T.reshape(-1, v, 3)
    k = basis.shape[0] if basis.ndim == 3 else -1
    basis = _check(basis, (k, v, 3), where, "basis")
    std = _check(np.asarray(std).ravel(), (k,), where, "std")
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= v:
        raise DatasetError(f"{where}: 'faces' must be (F, 3) 0-based ids below {v}")
    k = min(k, n_components or k)
    names = names or tuple(f"pc{c}" for c in range(k))
    directions = {n: np.eye(k)[c] for c, n in enumerate(names[:k])}
    return LinearModel(
        mean * scale, basis[:k] * std[:k, None, None] * scale, faces.astype(np.int64), directions
    )


def load_pca_npz(path: str | Path, n_components: int | None = None, scale: float = 1.0):
    """A linear model in .npz: ``mean``, ``basis``, ``std``, ``faces``; optional ``landmarks`` +
    ``triplets`` (or ``quadruplets``), ``part_labels``."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: unreadable .npz ({e})") from e
    missing = [k for k in ("mean", "basis", "std", "faces") if k not in z.files]
    if missing:
        raise DatasetError(f"{path}: missing arrays {missing} (need mean, basis, std, faces)")
    m = make_model(z["mean"], z["basis"], z["std"], z["faces"], str(path), n_components, scale)
    structure = None
    groups = "quadruplets" if "quadruplets" in z.files else "triplets"
    if "landmarks" in z.files and groups in z.files:
        structure = structure_from_arrays(z["landmarks"], z[groups], len(m.mean), str(path))
    labels = z["part_labels"].astype(np.int8) if "part_labels" in z.files else None
    return LinearModel(m.mean, m.basis, m.faces, m.directions, structure, labels)


def load_bfm2009(path: str | Path, n_components: int | None = None, scale: float = 1e-6):
    """Basel Face Model 2009 ``01_MorphableModel.mat`` (shapeMU, shapePC, shapeEV, tl 1-based;
    coordinates in micrometres)."""
    import scipy.io

    path = Path(path)
    try:
        d = scipy.io.loadmat(path)
    except (OSError, ValueError, NotImplementedError) as e:
        raise DatasetError(f"{path}: unreadable .mat ({e})") from e
    missing = [k for k in ("shapeMU", "shapePC", "shapeEV", "tl") if k not in d]
    if missing:
        raise DatasetError(f"{path}: missing {missing}; is this 01_MorphableModel.mat?")
    faces = np.asarray(d["tl"], dtype=np.int64) - 1
    return make_model(
        d["shapeMU"], d["shapePC"], d["shapeEV"], faces, str(path), n_components, scale
    )


def load_bfm2017(path: str | Path, n_components: int | None = None, scale: float = 1e-3):
    """Basel Face Model 2017 ``model2017-1_*.h5``: shape and (if present) expression models
    (``/shape/model/{mean,pcaBasis,pcaVariance}``, ``/shape/representer/cells`` (3, F);
    millimetres). Components are named ``shape_pc*`` then ``expression_pc*``."""
    try:
        import h5py
    except ImportError as e:
        raise SourceError("bfm2017 needs h5py: pip install 'rank3dgan[bfm2017]'") from e
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(f"{path}: unreadable .h5 ({e})") from e
    with f:
        need = ["shape/model/mean", "shape/model/pcaBasis", "shape/model/pcaVariance"]
        need.append("shape/representer/cells")
        missing = [k for k in need if k not in f]
        if missing:
            raise DatasetError(f"{path}: missing {missing}; is this a BFM 2017 model?")
        mean = f["shape/model/mean"][()]
        bases = [f["shape/model/pcaBasis"][()]]  # (3V, K)
        var = [f["shape/model/pcaVariance"][()]]
        names = [f"shape_pc{c}" for c in range(bases[0].shape[1])]
        if "expression/model/pcaBasis" in f:
            bases.append(f["expression/model/pcaBasis"][()])
            var.append(f["expression/model/pcaVariance"][()])
            names += [f"expression_pc{c}" for c in range(bases[1].shape[1])]
            if "expression/model/mean" in f:
                mean = mean + f["expression/model/mean"][()]
        faces = np.asarray(f["shape/representer/cells"][()]).T
    std = np.sqrt(np.concatenate(var))
    k = n_components
    return make_model(
        mean, np.concatenate(bases, axis=1), std, faces, str(path), k, scale, tuple(names)
    )


@dataclass(frozen=True)
class LinearModelSource:
    """Meshes sampled from a linear morphable model file."""

    path: str
    """The model file."""
    format: str = "pca-npz"
    """``pca-npz``, ``bfm2009`` or ``bfm2017``."""
    structure: str | None = None
    """Structure JSON (landmarks and triplets/quadruplet); required unless the .npz has one."""
    n_components: int | None = None
    """Use only the first K components (the paper used 10 for bodies)."""
    scale: float | None = None
    """File units -> metres (defaults: pca-npz 1, bfm2009 1e-6, bfm2017 1e-3)."""
    chart_size: int = 64

    @property
    def name(self) -> str:
        return self.format

    def _model(self) -> LinearModel:
        return _load_cached(self.format, str(self.path), self.n_components, self.scale)

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return tuple(self._model().directions)

    def template(self) -> Template:
        m = self._model()
        if self.structure is not None:
            structure = read_structure_json(self.structure, len(m.mean))
        elif m.structure is not None:
            structure = m.structure
        else:
            raise SourceError(
                f"{self.path}: no landmarks/triplets; pass a structure JSON (source option "
                "structure=PATH, CLI --structure PATH)"
            )
        labels = m.part_labels if m.part_labels is not None else np.zeros(len(m.mean), np.int8)
        if labels.shape != (len(m.mean),):
            raise DatasetError(f"{self.path}: part_labels must be ({len(m.mean)},)")
        names = tuple(f"part{k}" for k in range(int(labels.max()) + 1))
        return Template(m.mean, m.faces, structure, labels, names, self.chart_size)

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        m = self._model()
        check_attributes(attributes, self.attribute_names, self.name)
        d = np.stack([m.directions[a] for a in attributes])  # (A, K) unit rows
        alpha = rng.uniform(-FREE_SIGMA, FREE_SIGMA, (n, m.basis.shape[0]))
        ends = sample_ends(rng, n, len(attributes))
        target = ends * rng.uniform(*END_SIGMA, ends.shape)  # (N, A) in σ
        # Move alpha the least so that its projections on the directions hit the targets.
        alpha = alpha + (target - alpha @ d.T) @ np.linalg.pinv(d).T
        return Samples(
            params=alpha,
            param_names=tuple(f"alpha{k}" for k in range(alpha.shape[1])),
            attributes=alpha @ d.T,
            attribute_names=tuple(attributes),
            ends=ends,
            attribute_units=("sigma",) * len(attributes),
            info={"free_sigma": FREE_SIGMA, "end_sigma": END_SIGMA, "file": str(self.path)},
        )

    def vertices(self, params: np.ndarray) -> np.ndarray:
        m = self._model()
        flat = m.mean.reshape(-1) + params @ m.basis.reshape(len(m.basis), -1)  # (B, 3V)
        return flat.reshape(len(params), -1, 3).astype(np.float32)


_LOADERS = {"pca-npz": (load_pca_npz, 1.0), "bfm2009": (load_bfm2009, 1e-6)}
_LOADERS["bfm2017"] = (load_bfm2017, 1e-3)
_CACHE: dict[tuple, LinearModel] = {}


def _load_cached(fmt: str, path: str, k: int | None, scale: float | None) -> LinearModel:
    key = (fmt, path, k, scale)
    if key not in _CACHE:
        loader, default_scale = _LOADERS[fmt]
        if not Path(path).exists():
            raise DatasetError(f"{path}: model file not found")
        _CACHE.clear()
        _CACHE[key] = loader(path, k, default_scale if scale is None else scale)
    return _CACHE[key]
