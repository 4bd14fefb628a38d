"""Shared fixtures: test meshes made here, never downloaded; and what lets the suite run on
several cores (pytest-xdist, ``-n auto --dist loadfile`` in pyproject.toml) without two
processes building the same thing at once."""

from __future__ import annotations

import os

# The tests' networks are tiny: on a 2-core machine running two workers, each torch using two
# OpenMP threads would wait on each other. Set before torch is imported, so the subprocesses
# the tests start (``python -m rank3dgan ...``) inherit it too.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

import tinymodels  # noqa: E402
from testmeshes import OCTA_TRIPLETS, bumpy_sphere, disk_patch, extreme_landmarks  # noqa: E402

FIRST = "tests/training/test_learning.py"
"""The longest file of the suite (its fixture trains for minutes on one core): it starts first,
so its worker builds the anny cache (fresh clone) and then trains while the others run the
rest."""

ANNY_FREE = frozenset(
    f"tests/{name}.py"
    for name in (
        "test_benchmarks", "test_docs", "test_layering", "test_render", "test_sizes",
        "baselines/test_atlasnet", "baselines/test_gmm", "baselines/test_linear",
        "baselines/test_voxel",
        "charts/test_normalize", "charts/test_picture", "charts/test_structure_alignment",
        "cli/test_cli_charts", "cli/test_options",
        "data/test_dataset", "data/test_meshops", "data/test_own_meshes", "data/test_pairs",
        "data/test_user_sources",
        "evaluation/test_metrics", "evaluation/test_shapes",
        "geometry/test_flatten", "geometry/test_mesh_checks", "geometry/test_raster_operators",
        "geometry/test_voxelize",
        "models/test_basis", "models/test_landmark_layer", "models/test_losses",
        "models/test_model_layers", "models/test_networks",
        "training/test_monitor", "training/test_rank_head",
    )
)  # fmt: skip
"""Test files that never load an anny model: they run next, while the first worker builds the
anny cache, and every other test waits for that build before its fixtures are set up. A file
that starts using anny must leave this list; the check is that the listed files pass with
RANK3DGAN_CACHE=/proc/none, where any anny load fails."""

SLOW = (
    "tests/training/test_train.py",
    "tests/labels/test_own_data_walkthrough.py",
    "tests/data/test_anny_cache.py",
    "tests/apps/test_shipped.py",
    "tests/cli/test_cli_data.py",
    "tests/evaluation/test_slider_measures.py",
    "tests/evaluation/test_sample_distribution.py",
    "tests/evaluation/test_evaluate.py",
    "tests/training/test_distribution_options.py",
    "tests/baselines/test_cli_baselines.py",
)
"""The longest of the remaining files (measured), started before the short ones so that no
worker is left with a long file while the others have finished."""


def _relative(item) -> str:
    """The item's file as ``tests/...``, relative to the repository."""
    try:
        return item.path.relative_to(item.config.rootpath).as_posix()
    except ValueError:
        return str(item.path)


def _rank(path: str) -> int:
    if path == FIRST:
        return 0
    if path in ANNY_FREE:
        return 1
    if path in SLOW:
        return 2 + SLOW.index(path)
    return 2 + len(SLOW)


def pytest_collection_modifyitems(config, items):
    """Order files for the workers (``--dist loadfile --no-loadscope-reorder`` hands them out
    in this order, a file to a worker); tests keep their order within a file."""
    items.sort(key=lambda item: _rank(_relative(item)))


_anny_ready = False


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Build the anny cache once before any test that may use it. ``ensure_cache`` builds it
    under its own lock beside the cache (concurrent builds would corrupt it), so the workers,
    and separate pytest runs sharing one cache, wait for each other. No second lock here: a
    lock taken on the same file before calling it would deadlock this process."""
    global _anny_ready
    if _anny_ready or _relative(item) in ANNY_FREE:
        return
    from rank3dgan.data import anny_model

    anny_model.ensure_cache()
    _anny_ready = True


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """One intra-op thread per worker (see OMP_NUM_THREADS above), also where torch was
    imported before this file."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def build_once(tmp_path_factory):
    """``build_once(name, make)``: the folder ``name`` of this run, filled by ``make(folder)``
    once for all workers (the first that asks builds it under a file lock, the others wait).
    Under xdist the folder lies in the parent of the workers' base temp folders."""
    import shutil

    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base

    def build(name: str, make):
        folder = shared / name
        with FileLock(shared / f"{name}.lock"):
            if not (folder / ".built").exists():
                shutil.rmtree(folder, ignore_errors=True)  # a build that failed half-way
                folder.mkdir()
                make(folder)
                (folder / ".built").touch()
        return folder

    return build


@pytest.fixture(scope="session")
def tiny_run(build_once):
    """``data/`` (40 anny-body-lite meshes) and ``run/checkpoint-last.pt`` (cpu-body shrunk to
    3 steps, ranking weight and height) from `tinymodels`, built once per run and read, never
    written, by the apps and viewer tests."""

    def make(folder):
        tinymodels.tiny_dataset(folder / "data")
        tinymodels.tiny_checkpoint(folder / "data", folder / "run")

    return build_once("tiny-run", make)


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
