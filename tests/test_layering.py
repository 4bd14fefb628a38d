"""Every package imports only downward (README "What is here"), and no module imports itself back.

The check reads the source with ``ast``, so it sees every import, at the top of a module and
inside functions alike, without running any of it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "rank3dgan"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("rank3dgan", "atomic", "cache"),  # ground floor: the version, atomic writes, the cache ...
    ("render",),  # ... and the headless renderer (it writes PNGs through atomic)
    ("geometry",),
    ("charts",),
    ("data",),
    ("labels",),  # comparisons from people: reads datasets, renders meshes
    ("models",),
    ("trained",),
    ("baselines",),  # the comparison systems
    ("training", "evaluation", "apps"),  # siblings: none imports another
    ("viewer",),
    ("cli", "demo"),
    ("__main__",),  # `python -m rank3dgan` runs the CLI
)
"""Units of the package (its subpackages and top-level modules), lowest first. A unit may import
the units of lower rows and itself, nothing in its own row or above."""

SIBLING_EXCEPTIONS: dict[tuple[str, str], str] = {}
"""(importer, imported) pairs in one row that may import each other, with the reason. None now."""

TIER = {unit: row for row, units in enumerate(LAYERS) for unit in units}


def module_name(path: Path) -> str:
    """``src/rank3dgan/data/source.py`` -> ``rank3dgan.data.source`` (a package's ``__init__``
    is the package)."""
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    """Whether ``name`` (dotted, under rank3dgan) is a module or package of the source tree."""
    base = SRC.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def unit_of(name: str) -> str:
    """The layer unit of a dotted module name: ``rank3dgan.data.source`` -> ``data``."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "rank3dgan"


def imports(path: Path, text: str | None = None) -> list[tuple[int, str]]:
    """(line, imported rank3dgan module) for every import in a file (or ``text`` read as that
    file), at any depth.

    ``from rank3dgan.data import anny_body`` names the module ``rank3dgan.data.anny_body``;
    ``from rank3dgan.data import get_source`` names ``rank3dgan.data`` (its ``__init__``).
    """
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text() if text is None else text, filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((node.lineno, sub if is_module(sub) else target))
    ours = [(line, t) for line, t in found if t == "rank3dgan" or t.startswith("rank3dgan.")]
    return list(dict.fromkeys(ours))  # one entry per module a line imports


FILES = sorted(PACKAGE.rglob("*.py"))
GRAPH = {module_name(p): (p, imports(p)) for p in FILES}


def test_every_unit_has_a_layer():
    units = {unit_of(name) for name in GRAPH}
    assert units - set(TIER) == set(), "add the new package or module to LAYERS (and the README)"


def test_imports_only_go_down():
    wrong = []
    for name, (path, found) in GRAPH.items():
        unit = unit_of(name)
        for line, target in found:
            other = unit_of(target)
            if other == unit or TIER[other] < TIER[unit]:
                continue
            if (unit, other) in SIBLING_EXCEPTIONS:
                continue
            where = "in the same row as" if TIER[other] == TIER[unit] else "above"
            file = path.relative_to(SRC.parent)
            wrong.append(f"{file}:{line} imports {target} ({other} is {where} {unit})")
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


def test_no_module_imports_itself_back():
    """No import cycle between modules (the data source registry had one)."""
    edges = {name: {t for _, t in found if t in GRAPH and t != name} for name, (_, found) in
             GRAPH.items()}  # fmt: skip
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    assert not cycles, f"modules that import each other: {cycles}"


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from rank3dgan.charts.symmetry import SPHERE", ["rank3dgan.charts.symmetry"]),
        ("def f():\n    from rank3dgan.training import train", ["rank3dgan.training"]),
        ("from rank3dgan.data import anny_body", ["rank3dgan.data.anny_body"]),
        ("from . import errors", ["rank3dgan.data.errors"]),
        ("from ..charts import structure", ["rank3dgan.charts.structure"]),
        ("import numpy\nimport rank3dgan.atomic", ["rank3dgan.atomic"]),
    ],
)
def test_the_parser_sees_every_kind_of_import(source, expected):
    """The checker itself: top-level, function-level, submodule and relative imports."""
    path = PACKAGE / "data" / "source.py"
    assert [t for _, t in imports(path, source)] == expected


@pytest.mark.parametrize(
    "importer, target, message",
    [
        ("geometry/flatten.py", "rank3dgan.charts", "charts is above geometry"),
        ("training/loop.py", "rank3dgan.evaluation", "evaluation is in the same row as training"),
    ],
)
def test_a_planted_wrong_import_is_named(monkeypatch, importer, target, message):
    path = PACKAGE / importer
    monkeypatch.setitem(GRAPH, module_name(path), (path, [(21, target)]))
    with pytest.raises(AssertionError) as failure:
        test_imports_only_go_down()
    assert f"{importer}:21 imports {target} ({message})" in str(failure.value)


MOVED = [
    ("rank3dgan.charts.symmetry", "rank3dgan.geometry.kinds", ("SPHERE", "DISK", "KINDS")),
    ("rank3dgan.training.losses", "rank3dgan.models.losses", ("ranking_loss", "gradient_penalty")),
    ("rank3dgan.training.data", "rank3dgan.charts.normalize", ("ChartNormalizer",)),
    ("rank3dgan.training.calibration", "rank3dgan.trained", ("SliderCalibration",)),
    ("rank3dgan.training.config", "rank3dgan.trained.config",
     ("TrainConfig", "TrainingError", "config_from_dict", "apply_overrides", "describe_fields")),
    ("rank3dgan.training.checkpoint", "rank3dgan.trained",
     ("TrainedModel", "load_checkpoint", "read_checkpoint", "save_checkpoint", "export_model",
      "build_networks", "LAST")),
    ("rank3dgan.training", "rank3dgan.trained",
     ("TrainedModel", "TrainConfig", "TrainingError", "load_checkpoint", "read_checkpoint")),
    ("rank3dgan.data", "rank3dgan.data.registry", ("get_source", "source_names")),
]  # fmt: skip


@pytest.mark.parametrize("old, new, names", MOVED)
def test_moved_names_keep_their_old_paths(old, new, names):
    import importlib

    old_module, new_module = importlib.import_module(old), importlib.import_module(new)
    for name in names:
        assert getattr(old_module, name) is getattr(new_module, name), f"{old}.{name}"
