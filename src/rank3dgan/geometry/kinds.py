"""The two chart kinds (docs/charts.md): which orbifold a flattening embeds the mesh on.

* ``"sphere"``: orbifold Tutte embedding of type I, cone orders (4, 4, 2), one landmark triplet;
* ``"disk"``: the free square, 4 boundary landmarks in boundary order.

They live here, at the bottom, because the flattening and the rasteriser branch on them; the
symmetry groups of each kind are in :mod:`rank3dgan.charts.symmetry`.
"""

SPHERE = "sphere"
DISK = "disk"
KINDS = (SPHERE, DISK)
