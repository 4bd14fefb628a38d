"""What the benchmark scripts share: their arguments, loading a system, results rows, tables.

The scripts run from the repository root (``python benchmarks/NAME.py``), so this folder is on
``sys.path`` and they ``from common import ...``. Only the standard library is imported here:
torch and rank3dgan load where a function needs them, so every script's ``--help`` is quick.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
"""Where the scripts keep their rows (``*.jsonl``) and the pages made from them."""


def make_parser(doc: str | None) -> argparse.ArgumentParser:
    """A script's parser, described by the first paragraph of its docstring."""
    first = (doc or "").strip().split("\n\n")[0]
    return argparse.ArgumentParser(description=" ".join(first.split()))


def system_spec(text: str) -> tuple[str, str]:
    """``NAME=CKPT`` -> (name, checkpoint path): the value of a ``--system`` argument.

    Raises:
        argparse.ArgumentTypeError: no ``=``, or an empty name or path (argparse prints it).
    """
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give a system as NAME=CHECKPOINT, e.g. gan=runs/body/checkpoint-last.pt"
        )
    return name, path


def add_data(parser: argparse.ArgumentParser, required: bool = False, **kwargs: Any) -> None:
    """``--data DIR``: a dataset directory (``rank3dgan prepare``)."""
    kwargs.setdefault("help", "dataset directory")
    parser.add_argument("--data", required=required, **kwargs)


def add_systems(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """``--system NAME=CKPT``, repeatable: ``args.system`` is a list of (name, path)."""
    parser.add_argument(
        "--system", action="append", default=[], required=required, type=system_spec,
        metavar="NAME=CKPT", help="a Rank3DGAN or baseline checkpoint, by the row's name",
    )  # fmt: skip


def add_rows(parser: argparse.ArgumentParser, store: str, table: bool = True) -> None:
    """``--label``, ``--append`` (to ``results/<store>``) and, with ``table``, ``--table``."""
    parser.add_argument("--label", default="", help="stored with each row (e.g. the recipe)")
    parser.add_argument("--append", action="store_true", help=f"append to results/{store}")
    if table:
        parser.add_argument("--table", action="store_true", help=f"print {store} as markdown")


def load_system(path: str | os.PathLike, device: str = "cpu", calibrated: bool = True) -> Any:
    """A Rank3DGAN model (its slider calibration applied) or a baseline, from one read of its
    checkpoint (``rank3dgan.baselines.load_system``)."""
    from rank3dgan.baselines import load_system as load

    return load(path, device, calibrated=calibrated)


def load_fcn(path: str | os.PathLike | None) -> Any:
    """The chart FCN of a dataset (``rank3dgan train-fcn``), or None without a path."""
    if not path:
        return None
    from rank3dgan.evaluation.fcn import load_fcn as load

    return load(path)


def command_line() -> str:
    """How this process was started, as a shell would take it back."""
    return shlex.join(sys.argv)


def read_rows(path: str | os.PathLike) -> list[dict]:
    """The JSON rows of a ``.jsonl`` file, in order (none for a missing file)."""
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_row(path: str | os.PathLike, row: dict, default: Any = None) -> dict:
    """Append ``row`` to a ``.jsonl`` file, with the command line that made it under
    ``"command"`` unless the row names one; returns what was written."""
    stored = {**row, "command": row.get("command", command_line())}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as handle:
        handle.write(json.dumps(stored, default=default) + "\n")
    return stored


def cell(value: Any, spec: str = ".2f") -> str:
    """A number formatted for a table: "–" for a missing or non-finite one."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return format(value, spec)


def table_row(cells: Iterable[str]) -> str:
    """One markdown table row."""
    return "| " + " | ".join(cells) + " |"


def table_head(head: Iterable[str]) -> list[str]:
    """A markdown table's header row and its separator."""
    head = list(head)
    return [table_row(head), "|" + "---|" * len(head)]


def machine() -> dict:
    """The platform and core count a figure was measured on."""
    return {"platform": platform.platform(), "cpus": os.cpu_count()}
