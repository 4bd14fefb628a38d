"""Mesh checks and I/O, Laplacian, orbifold flattening, rasteriser, operators W and L."""
