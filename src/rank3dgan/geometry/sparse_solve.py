"""Sparse solves for flattening, with the fill-reducing analysis reused across solves.

The flattening systems of one mesh connectivity all share one sparsity pattern (the uncut
Laplacian plus identity rows for fixed vertices), so the ordering/symbolic analysis is done
once and reused for every triplet and every mesh of that connectivity.

Backends:

* ``"cholmod"``: scikit-sparse's CHOLMOD (optional accelerator, ``pip install
  rank3dgan[cholmod]``), symbolic analysis reused, complex Hermitian supported;
* ``"scipy"``: SuperLU, always available; the column ordering of the first factorisation is
  reused and later matrices are factorised pre-permuted with the symmetric-mode options.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

BACKENDS = ("auto", "scipy", "cholmod")


def cholmod_available() -> bool:
    """Whether scikit-sparse's CHOLMOD can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


class PatternSolver:
    """Solves ``A x = b`` for many Hermitian positive-definite ``A`` of one sparsity pattern.

    Args:
        backend: ``"auto"`` (CHOLMOD when installed, else scipy), ``"scipy"`` or ``"cholmod"``.
    """

    def __init__(self, backend: str = "auto") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown solver backend {backend!r}; expected one of {BACKENDS}")
        if backend == "auto":
            backend = "cholmod" if cholmod_available() else "scipy"
        if backend == "cholmod" and not cholmod_available():
            raise ImportError(
                "solver backend 'cholmod' needs scikit-sparse: apt-get install libsuitesparse-dev"
                " && pip install 'scikit-sparse==0.4.16' (or use --solver scipy)"
            )
        self.backend = backend
        self._analysis = None  # CHOLMOD symbolic factor
        self._perm: np.ndarray | None = None  # scipy: reused column ordering
        self._pattern_key: tuple[int, int] | None = None

    def _check_pattern(self, matrix: sp.csc_matrix) -> bool:
        key = (matrix.shape[0], matrix.nnz)
        fresh = self._pattern_key != key
        self._pattern_key = key
        return fresh

    def solve(self, matrix: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
        """Solve one system.

        Args:
            matrix: Hermitian positive-definite, shape (N, N); real or complex.
            rhs: shape (N,) or (N, M).

        Returns:
            Solution with the shape of ``rhs``.
        """
        matrix = sp.csc_matrix(matrix)
        fresh = self._check_pattern(matrix)
        if self.backend == "cholmod":
            from sksparse.cholmod import analyze

            if fresh or self._analysis is None:
                self._analysis = analyze(matrix, ordering_method="nesdis")
            factor = self._analysis.cholesky(matrix)
            return factor(rhs)
        if fresh or self._perm is None:
            self._perm = fill_reducing_order(matrix)
        perm = self._perm
        permuted = matrix[perm][:, perm]
        lu = spla.splu(
            permuted,
            permc_spec="NATURAL",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
        x = lu.solve(rhs[perm])
        out = np.empty_like(x)
        out[perm] = x
        return out


def fill_reducing_order(matrix: sp.csc_matrix) -> np.ndarray:
    """A symmetric fill-reducing ordering of a matrix's pattern.

    SuperLU's COLAMD ordering of a real SPD surrogate with the same pattern (a graph Laplacian
    plus identity), inverted so that ``A[p][:, p]`` is the matrix to factor without pivoting.
    Ordering the surrogate is cheap and well behaved; ordering the complex flattening matrices
    directly sometimes took 60x longer because of off-diagonal pivoting.

    Args:
        matrix: square sparse matrix, shape (N, N).

    Returns:
        Permutation, shape (N,).
    """
    pattern = sp.csc_matrix(matrix, copy=True)
    pattern.data = np.full(len(pattern.data), -1.0)
    pattern.setdiag(0.0)
    degree = -np.asarray(pattern.sum(axis=1)).ravel()
    surrogate = (pattern + sp.diags(degree + 1.0)).tocsc()
    lu = spla.splu(surrogate, permc_spec="COLAMD")
    # SuperLU factors A[:, inv(perm_c)]; reusing the ordering symmetrically needs the inverse.
    return np.argsort(lu.perm_c)
