"""Shared fixtures: test meshes made here, never downloaded."""

from __future__ import annotations

import pytest
import torch

from testmeshes import OCTA_TRIPLETS, bumpy_sphere, disk_patch, extreme_landmarks


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """The tests' networks are tiny: on a 2-core machine, often busy, two OpenMP threads wait
    on each other, so one thread is several times faster."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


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
