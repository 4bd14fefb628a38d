"""Shared fixtures: test meshes made here, never downloaded."""

from __future__ import annotations

import pytest

from testmeshes import OCTA_TRIPLETS, bumpy_sphere, disk_patch, extreme_landmarks


@pytest.fixture(scope="session")
def sphere_mesh():
    return bumpy_sphere(3)


@pytest.fixture(scope="session")
def sphere_structure(sphere_mesh):
    from rank3dgan.charts.structure import ChartStructure

    return ChartStructure(extreme_landmarks(sphere_mesh[0]), OCTA_TRIPLETS)


@pytest.fixture(scope="session")
def disk_mesh():
    return disk_patch(4)
