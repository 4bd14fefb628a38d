"""The user guide stays true: every repository path it cites exists, the training reference
matches the config, and no tracker history ("round 7", "the editing issue") is left in the
README, the docs or the code.

Reads text only (no anny, no training); the field reference imports the config.
"""

from __future__ import annotations

import importlib.util
import itertools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "rank3dgan"
GUIDE = sorted(
    [ROOT / "README.md", ROOT / "benchmarks" / "README.md", ROOT / "models" / "README.md"]
    + list((ROOT / "docs").glob("*.md"))
)
"""The pages whose cited paths must exist."""

PATH_SUFFIXES = (".md", ".py", ".pt", ".json", ".jsonl", ".png", ".npz", ".csv", ".html")
"""A token with no '/' is taken for a repository path only when it ends in one of these."""

USER_CREATED = tuple(
    re.compile(pattern)
    for pattern in (
        # Folders the commands create when a user runs them: the demo's and the examples'
        # output, run directories, prepared datasets, reports, answer files, caches and the
        # virtual environment `make` sets up. None of them is in the repository.
        r"(out|runs?|data|report|answers|\.venv|\.cache)(/.*)?",
        # Placeholder folders in capitals: RUN/checkpoint-last.pt, DIR/structure.json, OUT/...
        r"(.*/)?[A-Z][A-Z0-9_]*/.*",
        # Placeholder files in capitals: FCN.pt, NEW.pt, CKPT.pt.
        r"(.*/)?[A-Z][A-Z0-9_]*\.pt",
        # Placeholders in angle brackets: models/reports/<model>/, out/inspect/<name>.
        r".*<[^>]*>.*",
    )
)
"""Cited paths that name what a user makes, not a file of the repository."""

OUTPUT_NAMES = frozenset(
    {
        # Files the commands write into an output folder (a run, a dataset, a report, the
        # generate / edit output) or the working directory; cited by their bare names.
        "checkpoint-last.pt", "config.json", "log.jsonl", "latents.json", "grid.png",
        "results.json", "report.md", "record.json", "dataset.json", "pairs.csv",
        "structure.json", "structure.png", "meshes.png", "charts.png",
        "athletic.csv", "sim.csv", "values.npy", "pairs.npz", "charts.npz", "face.npz",
    }
)  # fmt: skip
"""Bare file names of outputs; snapshots and FCN files are matched by OUTPUT_PATTERNS."""
OUTPUT_PATTERNS = (
    re.compile(r"checkpoint-step-N+\.pt"),  # the snapshots `snapshot_every` keeps in a run
    re.compile(r"fcn[\w-]*\.pt"),  # chart FCNs `rank3dgan train-fcn --out` writes
)

WORDING_ALLOWED: dict[str, str] = {}
"""Source files still allowed tracker wording or citations of files not in the repository,
with what is left in each. A listed file that is clean fails the stale-entry test."""


def _code_spans(text: str) -> tuple[list[str], list[str]]:
    """(fenced code blocks, inline code spans) of a markdown page."""
    blocks = re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.S | re.M)
    rest = re.sub(r"^```[^\n]*\n.*?^```", "", text, flags=re.S | re.M)
    return blocks, re.findall(r"`([^`\n]+)`", rest)


def _expand(path: str) -> list[str]:
    """``a.{json,png}`` -> ``a.json``, ``a.png``."""
    match = re.search(r"\{([^{}]*)\}", path)
    if not match:
        return [path]
    return list(
        itertools.chain.from_iterable(
            _expand(path[: match.start()] + part + path[match.end() :])
            for part in match.group(1).split(",")
        )
    )


def _as_path(token: str) -> str | None:
    """The repository path a token of code names, or None when it names none."""
    token = token.strip("\"'()[],;:")
    token = token.removeprefix("./")
    if not re.fullmatch(r"[A-Za-z_.][\w./*{},<>-]*", token, flags=re.A) or "://" in token:
        return None
    if token in (".", "..") or token.startswith(".."):
        return None
    if "/" not in token and not token.endswith(PATH_SUFFIXES):
        return None
    if any(p.fullmatch(token) for p in USER_CREATED):
        return None
    if token in OUTPUT_NAMES or any(p.fullmatch(token) for p in OUTPUT_PATTERNS):
        return None
    return token


def _exists(path: str, bases: tuple[Path, ...]) -> bool:
    for candidate in _expand(path.rstrip("/")):
        if not any(
            (any(base.glob(candidate)) if "*" in candidate else (base / candidate).exists())
            for base in bases
        ):
            return False
    return True


def cited_paths(page: Path) -> list[tuple[str, tuple[Path, ...]]]:
    """Every repository path a page cites, with the folders it may be relative to.

    Links resolve against the page's folder, as a markdown viewer does; paths in code against
    the page's folder or the repository root (commands run from the root).
    """
    text = page.read_text(encoding="utf-8")
    blocks, spans = _code_spans(text)
    out: list[tuple[str, tuple[Path, ...]]] = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        target = target.split("#", 1)[0]
        if target and "://" not in target and not target.startswith("mailto:"):
            out.append((target, (page.parent,)))
    for token in itertools.chain.from_iterable(s.split() for s in blocks + spans):
        path = _as_path(token)
        if path is not None:
            out.append((path, (page.parent, ROOT)))
    return out


@pytest.mark.parametrize("page", GUIDE, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_cited_paths_exist(page):
    missing = sorted({path for path, bases in cited_paths(page) if not _exists(path, bases)})
    assert not missing, (
        f"{page.relative_to(ROOT)} cites paths that are not in the repository: {missing} "
        "(a placeholder for something the user creates goes in USER_CREATED or OUTPUT_NAMES)"
    )


def test_path_check_fires(tmp_path):
    """The check finds missing paths in links, code spans and code blocks, and lets
    placeholders, outputs, anchors and web addresses through."""
    page = tmp_path / "page.md"
    page.write_text(
        "`docs/nowhere.md`, [a](gone.md), [b](#anchor), [c](https://example.org/x.md)\n"
        "```sh\npython benchmarks/missing.py --out out/x RUN/checkpoint-last.pt\n```\n"
        "`RUN/checkpoint-last.pt` `out/demo/` `data/lite3000` `FCN.pt` `grid.png` `models/*.pt`"
        " `README.md` `checkpoint-step-NNNNNNN.pt` `models/reports/<model>/`\n"
    )
    cited = {path: bases for path, bases in cited_paths(page)}
    assert set(cited) == {
        "docs/nowhere.md", "gone.md", "benchmarks/missing.py", "models/*.pt", "README.md",
    }  # fmt: skip
    missing = {path for path, bases in cited.items() if not _exists(path, bases)}
    assert missing == {"docs/nowhere.md", "gone.md", "benchmarks/missing.py"}
    assert _expand("a.{json,png}") == ["a.json", "a.png"]


NUMBER_WORDS = "one|two|three|four|five|six|seven|eight|nine|ten|eleven|twelve"
ORDINALS = "first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth"
HISTORY = re.compile(
    rf"\brounds?[- ](?:\d+|{NUMBER_WORDS})\b"  # round 7, round-seven, rounds two and three
    rf"|\b(?:{ORDINALS})[- ]round\b"  # the second round
    r"|\bissues?\s*#?\d+"  # issue 31, issue #20
    r"|\b(\w+)[- ]issue(?:s|'s)?\b(?!\s*#?\d)",  # the editing issue, (arms issue), the issue's
    flags=re.I,
)
NOT_TRACKER = frozenset({"an", "no", "known", "open", "github", "to", "may", "can", "will"})
"""Words before "issue" that do not point at a tracker ("an issue", "no issue")."""
MISSING_FILE = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.md)\b")


def history_wording(text: str) -> list[str]:
    """Every tracker or round reference in a text."""
    found = []
    for match in HISTORY.finditer(text):
        if match.group(1) and match.group(1).lower() in NOT_TRACKER:
            continue
        found.append(match.group(0))
    return found


def missing_md_citations(text: str) -> list[str]:
    """``*.md`` files a source text cites that are in neither the root nor docs/."""
    return [
        name
        for name in MISSING_FILE.findall(text)
        if name not in OUTPUT_NAMES
        and not (ROOT / name).is_file()
        and not (ROOT / "docs" / name).is_file()
    ]


def _wording_files() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    files += sorted((ROOT / "docs").glob("*.py")) + sorted(SRC.rglob("*.py"))
    return files


def _wording_problems(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    problems = history_wording(text)
    if path.suffix == ".py":
        problems += [f"{name} (not in the repository)" for name in missing_md_citations(text)]
    return problems


def test_no_history_in_guide_or_code():
    """History goes in CHANGELOG.md; the guide and the code describe the tool as it is."""
    bad = {}
    for path in _wording_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel not in WORDING_ALLOWED and (problems := _wording_problems(path)):
            bad[rel] = problems
    assert not bad, (
        "tracker or round wording, or citations of files not in the repository (history goes "
        f"in CHANGELOG.md, targets in docs/targets.md): {bad}"
    )


def test_wording_allow_list_is_not_stale():
    clean = [rel for rel in WORDING_ALLOWED if not _wording_problems(ROOT / rel)]
    assert not clean, f"remove these clean files from WORDING_ALLOWED: {clean}"


def test_wording_check_fires():
    text = (
        "Round seven reshipped it (round 8; the second round), as the editing issue and "
        "issue #20 and issue 31 asked (the issue's trial). An issue, no issue. Round trip."
    )
    assert history_wording(text) == [
        "Round seven", "round 8", "second round", "editing issue", "issue #20", "issue 31",
        "the issue's",
    ]  # fmt: skip
    assert missing_md_citations("(DESIGN.md §7; docs/targets.md; report.md)") == ["DESIGN.md"]


def _config_reference():
    spec = importlib.util.spec_from_file_location(
        "config_reference", ROOT / "docs" / "config_reference.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_training_reference_matches_config():
    """docs/training.md's preset and field tables are what the config renders."""
    reference = _config_reference()
    assert reference.current() == reference.render(), (
        "docs/training.md's config reference is stale: run `python docs/config_reference.py`"
    )


def test_training_reference_lists_every_field():
    from rank3dgan.training.config import TRAIN_PRESETS, TrainConfig

    table = _config_reference().render()
    for name in TrainConfig.__dataclass_fields__:
        assert f"| `{name}` |" in table
    for name in TRAIN_PRESETS:
        assert f"| `{name}` |" in table


SETTING = re.compile(r"^(?:--set )?([a-z][a-z0-9_]*)=(?!=)")


def test_settings_in_the_guide_are_config_fields():
    """A `KEY=VALUE` setting the README or a docs page shows names a field that exists.

    docs/results.md is left out: it keeps the conclusion of ablations whose options are gone.
    """
    from rank3dgan.training.config import TrainConfig

    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    unknown = {}
    for page in pages:
        if page.name == "results.md":
            continue
        blocks, spans = _code_spans(page.read_text(encoding="utf-8"))
        names = {m.group(1) for span in spans if (m := SETTING.match(span))}
        if missing := sorted(names - set(TrainConfig.__dataclass_fields__)):
            unknown[page.relative_to(ROOT).as_posix()] = missing
    assert not unknown, f"settings of config fields that do not exist: {unknown}"
    assert SETTING.match("--set latent_dim=64").group(1) == "latent_dim"
    assert not SETTING.match("torch==2.13.0")
