"""The answers file: one CSV row per comparison a person (or the simulated labeller) gave.

Columns::

    seq        1, 2, 3 ... in the order the answers were given
    time       seconds since the epoch (UTC), when the answer reached the server
    labeller   an id per browser session (or ``simulated``)
    attribute  the attribute asked about
    left       dataset index of the mesh shown on the left
    right      dataset index of the mesh shown on the right
    answer     ``left``, ``right``, ``same`` (about the same) or ``unsure`` (can't tell);
               ``undo`` on a row that takes back an earlier one
    undoes     on an ``undo`` row, the seq of the answer taken back (empty otherwise)

The file is only ever appended to, and every row is flushed and synced to disk before the page
hears that it was taken, so a killed server loses nothing that was answered. An answer taken
back stays in the file; the ``undo`` row after it marks it, and `read_answers` skips both.

A hand-written file needs only ``left``, ``right`` and ``answer``: the other columns are
optional (seq defaults to the row's position, labeller to ``anonymous``).
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

COLUMNS = ("seq", "time", "labeller", "attribute", "left", "right", "answer", "undoes")
ANSWERS = ("left", "right", "same", "unsure")
"""What a person can answer: the left mesh has more, the right has more, about the same, can't
tell."""
UNDO = "undo"
REQUIRED = ("left", "right", "answer")


class AnswersError(ValueError):
    """A malformed answers file; the message names the file and the row."""


@dataclass(frozen=True)
class Answers:
    """The live answers of a file (undone ones removed), in the order given."""

    seq: np.ndarray
    """(R,) int64 sequence numbers."""
    row: np.ndarray
    """(R,) int64 line number of each answer in the file (the header is line 1)."""
    labeller: tuple[str, ...]
    """(R,) labeller ids."""
    left: np.ndarray
    """(R,) int64 dataset index of the left mesh."""
    right: np.ndarray
    """(R,) int64 dataset index of the right mesh."""
    answer: tuple[str, ...]
    """(R,) one of `ANSWERS`."""
    attribute: tuple[str, ...]
    """(R,) attribute asked about ("" where the file has no such column)."""
    undone: int = 0
    """How many answers were taken back (not in the arrays)."""

    def __len__(self) -> int:
        return len(self.seq)

    @property
    def counts(self) -> dict[str, int]:
        """How many answers of each kind."""
        return {a: sum(x == a for x in self.answer) for a in ANSWERS}


def _as_int(value: str, what: str, where: str) -> int:
    try:
        return int(value.strip())
    except (ValueError, AttributeError):
        raise AnswersError(f"{where}: {what} must be an integer, got {value!r}") from None


def read_answers(path: str | os.PathLike, n_meshes: int | None = None) -> Answers:
    """Read an answers file, skipping answers that were taken back.

    Args:
        path: the CSV.
        n_meshes: the dataset's mesh count N; indices must be in [0, N).

    Returns:
        The live answers.

    Raises:
        AnswersError: a missing file or column, or a row that names an unknown mesh, pairs a
            mesh with itself, has an unknown answer or undoes an answer that is not there;
            the message gives the row's line number.
    """
    path = Path(path)
    if not path.exists():
        raise AnswersError(f"{path}: answers file missing")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        missing = [c for c in REQUIRED if c not in fields]
        if missing:
            optional = ",".join(c for c in COLUMNS if c not in REQUIRED)
            raise AnswersError(
                f"{path}: header has no {', '.join(missing)} column; it needs at least "
                f"{','.join(REQUIRED)} (and optionally {optional})"
            )
        rows: dict[int, tuple] = {}
        undone: set[int] = set()
        for line, rec in enumerate(reader, start=2):
            where = f"{path}:{line}"
            if None in rec or any(rec.get(c) is None for c in REQUIRED):
                raise AnswersError(f"{where}: expected {len(fields)} fields")
            seq = _as_int(rec["seq"], "seq", where) if rec.get("seq") else line - 1
            answer = rec["answer"].strip()
            if answer == UNDO:
                target = _as_int(rec.get("undoes") or "", "undoes", where)
                if target not in rows or target in undone:
                    raise AnswersError(f"{where}: undoes answer {target}, which is not there")
                undone.add(target)
                continue
            if answer not in ANSWERS:
                raise AnswersError(
                    f"{where}: answer {answer!r} is not one of {', '.join(ANSWERS)} (or {UNDO})"
                )
            left = _as_int(rec["left"], "left", where)
            right = _as_int(rec["right"], "right", where)
            for name, k in (("left", left), ("right", right)):
                if k < 0 or (n_meshes is not None and k >= n_meshes):
                    bound = f"[0, {n_meshes})" if n_meshes is not None else ">= 0"
                    raise AnswersError(f"{where}: {name} mesh {k} is unknown (indices {bound})")
            if left == right:
                raise AnswersError(f"{where}: mesh {left} is compared with itself")
            if seq in rows:
                raise AnswersError(f"{where}: seq {seq} appears twice")
            labeller = (rec.get("labeller") or "anonymous").strip()
            attribute = (rec.get("attribute") or "").strip()
            rows[seq] = (seq, line, labeller, left, right, answer, attribute)
    live = [r for s, r in rows.items() if s not in undone]
    return Answers(
        seq=np.array([r[0] for r in live], np.int64),
        row=np.array([r[1] for r in live], np.int64),
        labeller=tuple(r[2] for r in live),
        left=np.array([r[3] for r in live], np.int64),
        right=np.array([r[4] for r in live], np.int64),
        answer=tuple(r[5] for r in live),
        attribute=tuple(r[6] for r in live),
        undone=len(undone),
    )


class AnswersFile:
    """Appends answers to a CSV, each row synced to disk before `append` returns.

    Opening an existing file resumes it: its header is checked, a torn last line (a process
    killed mid-write) is cut off, and numbering goes on after its last row.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.last_seq = 0
        if self.path.exists() and self.path.stat().st_size > 0:
            self._resume()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "w", newline="") as f:
                f.write(",".join(COLUMNS) + "\n")
                f.flush()
                os.fsync(f.fileno())
        self._file = open(self.path, "a", newline="")  # noqa: SIM115 (kept open: appended to)

    def _resume(self) -> None:
        data = self.path.read_bytes()
        header = data.split(b"\n", 1)[0].decode().strip()
        if tuple(header.split(",")) != COLUMNS:
            raise AnswersError(
                f"{self.path}: not an answers file written by `rank3dgan label` (header "
                f"{header!r}); choose another --out"
            )
        if not data.endswith(b"\n"):  # torn last row: it was never acknowledged
            with open(self.path, "r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)
        for rec in csv.DictReader(io.StringIO(self.path.read_text())):
            if rec.get("seq"):
                self.last_seq = max(self.last_seq, int(rec["seq"]))

    def append(
        self, labeller: str, attribute: str, left: int, right: int, answer: str, undoes: int = 0
    ) -> int:
        """Write one row and sync it; returns its seq."""
        self.last_seq += 1
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [
                self.last_seq,
                f"{time.time():.3f}",
                labeller,
                attribute,
                left,
                right,
                answer,
                undoes or "",
            ]
        )
        self._file.write(buf.getvalue())
        self._file.flush()
        os.fsync(self._file.fileno())
        return self.last_seq

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> AnswersFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
