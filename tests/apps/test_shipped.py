"""The shipped models (models/*.pt): every command works on them, and each slider is judged
with independent measures (volume, height, size, arm angle, a ridge fitted on real meshes)
through the real ``evaluate`` path, against the numbers of its model card
(``models/cards.json``), never with the model's own ranker. Skipped until the models are
trained. RANK3DGAN_MODELS=DIR points them at candidate models elsewhere."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rank3dgan.apps.edit import edit, transfer
from rank3dgan.apps.generate import generate

MODELS = Path(os.environ.get("RANK3DGAN_MODELS", Path(__file__).resolve().parents[2] / "models"))
SHIPPED = [
    ("body-weight-cpu.pt", "weight"),
    ("face-happy-cpu.pt", "happy"),
    ("body-weight-gender-cpu.pt", "weight"),
    ("arms-raised-cpu.pt", "raised_arms"),
    ("face-age-gender-cpu.pt", "age"),
    ("face-expressions-cpu.pt", "surprise"),
]
CARDS = Path(__file__).resolve().parents[2] / "models" / "cards.json"


@pytest.fixture(scope="module")
def fresh_data(tmp_path_factory):
    """name -> a dataset directory of 300 fresh meshes (seed 11, none the model saw) of the
    model's source and attributes, prepared once per model for every test of this module."""
    import json

    from rank3dgan.data import prepare_dataset

    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            card = json.loads(CARDS.read_text())[name]
            made[name] = prepare_dataset(
                card["source"], tmp_path_factory.mktemp("fresh") / "data", n_meshes=300,
                n_pairs=60, holdout=0.2, seed=11, attributes=tuple(card["attributes"]),
                source_options=card.get("source_options"),
            ).path  # fmt: skip
        return made[name]

    return get


def _shipped(name: str) -> Path:
    path = MODELS / name
    if not path.is_file():
        pytest.skip("shipped model not trained yet")
    return path


@pytest.mark.parametrize(("name", "attribute"), SHIPPED)
def test_shipped_model_generates_a_sweep(name, attribute, tmp_path):
    path = _shipped(name)
    count, steps = 2, 3
    result = generate(
        path, tmp_path / "sweep", attributes=(attribute,), steps=steps, count=count, size=64
    )
    assert len(result.files) == count * steps and result.grid.is_file()
    assert np.isfinite(result.verts).all()


@pytest.mark.parametrize("name", [n for n, _ in SHIPPED])
def test_shipped_slider_meets_its_model_card_on_independent_measures(name, fresh_data):
    """A quick ``evaluate`` (16 latents x 3 r) on freshly prepared data of the model's source:
    effect and leakage on independent measures match the card, within sampling error."""
    import json

    from rank3dgan.evaluation import EvalConfig, evaluate

    path = _shipped(name)
    card = json.loads(CARDS.read_text())[name]
    data = fresh_data(name)
    cfg = EvalConfig(n_samples=32, sweep_latents=16, sweep_steps=3, kid_subsets=2,
                     max_train_reference=240, fcn_steps=1, editing_meshes=0)  # fmt: skip
    report = evaluate(path, data, config=cfg)
    for attribute, expected in card["sliders"].items():
        control = report["control"][attribute]
        assert control["effect_measure"] == expected["measure"]
        effect = control["effect_sd"]
        assert abs(effect - expected["effect_sd"]) <= 0.25 * abs(expected["effect_sd"]) + 0.15
        for measure, limit in expected["leakage_at_most"].items():
            assert control["leakage"][measure]["leakage"] <= limit, (measure, control["leakage"])
        assert control["sweep_nearest_real_ratio"] <= expected["sweep_ratio_at_most"]
        # Each docs/targets.md target the card reports as met holds on this re-measurement too.
        met = expected.get("targets_met", {})
        if met.get("effect_sd"):
            assert effect >= card["targets"]["effect_sd"], effect
        if met.get("ends_inside"):
            # The card's percentiles are of 2,000 real meshes, these of 240: their p2 / p98
            # move by about 1% of the range (one standard error of an order statistic there),
            # so the sweep's median ends must be inside them within 2% of the range.
            ends = control["ends"]
            slack = 0.02 * (ends["real_p98"] - ends["real_p2"])
            assert ends["real_p2"] - slack <= ends["low_end_median"], ends
            assert ends["high_end_median"] <= ends["real_p98"] + slack, ends
        if met.get("sweep_ratio"):
            assert control["sweep_nearest_real_ratio"] <= card["targets"]["sweep_ratio"]
        for key, ok in met.items():
            if ok and key.startswith("leakage "):
                measure = key.removeprefix("leakage ")
                value = control["leakage"][measure]["leakage"]
                assert value <= expected["leakage_targets"][measure], (measure, value)
    if card.get("targets_met", {}).get("random_ratio"):
        assert report["nearest_real"]["ratio"] <= card["targets"]["random_ratio"]


def _distribution_met() -> list[str]:
    """Shipped models whose card reports a COV or 1-NNA target as met (the others have no
    distribution target to hold; arms-raised-cpu is round two's)."""
    import json

    cards = json.loads(CARDS.read_text()) if CARDS.is_file() else {}
    return [n for n, _ in SHIPPED if any(cards.get(n, {}).get("targets_met", {}).get(k)
                                         for k in ("cov", "one_nna"))]  # fmt: skip


@pytest.mark.parametrize("name", _distribution_met())
def test_shipped_random_samples_cover_the_data_as_the_card_says(name, fresh_data):
    """COV and 1-NNA of 60 random samples against 60 fresh held-out meshes, per-vertex,
    through ``distribution_report`` (what benchmarks/diversity.py and compare.py use): each
    target the card reports as met holds within the sampling error of 60 meshes (0.05; the
    real-vs-real figures on these sets sit 0.03-0.08 from their 300-mesh values)."""
    import json

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.sample_distribution import distribution_report
    from rank3dgan.trained import load_checkpoint

    path = _shipped(name)
    card = json.loads(CARDS.read_text())[name]
    met = card["targets_met"]
    report = distribution_report(load_checkpoint(path), load_dataset(fresh_data(name)), samples=60)
    gen = report["generated"]
    if met.get("cov"):
        assert gen["cov"] >= card["targets"]["cov"] - 0.05, (gen, report["real"])
    if met.get("one_nna"):
        assert gen["one_nna"] <= card["targets"]["one_nna"] + 0.05, (gen, report["real"])


_EDITING_REPORTS: dict[str, dict] = {}
"""Model -> its editing report on the fresh data (the file runs on one worker)."""


@pytest.mark.parametrize(("name", "attribute"), SHIPPED)
def test_shipped_model_edits_and_transfers(name, attribute, tmp_path, fresh_data):
    """The apps run on the shipped file, and the editing section (r* Spearman, transfer
    carried, edit --to) re-measured on fresh held-out meshes with the independent measures
    holds each editing target the card reports as met (within the sampling error of 4
    transfers and 6 edits)."""
    import json

    from rank3dgan.data import load_dataset
    from rank3dgan.evaluation.editing_section import editing_report
    from rank3dgan.trained import load_checkpoint

    path = _shipped(name)
    pair = generate(path, tmp_path / "pair", attributes=(attribute,), steps=2, size=32)
    low, high = pair.files
    edited = edit(path, low, tmp_path / "edit", attribute=attribute, steps=3, size=64)
    assert np.isfinite(edited.verts).all() and edited.grid.is_file()
    moved = transfer(path, high, low, tmp_path / "moved.obj", attribute=attribute)
    assert np.isfinite(moved.verts).all() and moved.out.is_file()
    card = json.loads(CARDS.read_text())[name]
    data = load_dataset(fresh_data(name))
    if name not in _EDITING_REPORTS:  # every attribute's, once per model
        _EDITING_REPORTS[name] = editing_report(load_checkpoint(path), data, meshes=12, pairs=2,
                                                edits=2)  # fmt: skip
    report = _EDITING_REPORTS[name]
    # Through the real CLI: edit --to on a held-out mesh, judged by a ridge estimate fitted on
    # the fresh training meshes (where among them the edited mesh's estimate lands).
    from rank3dgan.apps.meshio import read_mesh, write_mesh
    from rank3dgan.cli import main as cli_main
    from rank3dgan.evaluation.estimators import RidgeEstimator

    train = data.mesh_split == 0
    names = list(data.attribute_names)
    ridge = RidgeEstimator.fit(data.verts[train], data.attributes[train], names)
    real = np.sort(ridge.predict(data.verts[train])[:, names.index(attribute)])
    mesh = write_mesh(data.verts[np.flatnonzero(~train)[0]], data.faces, tmp_path / "in.obj", "obj")
    landed = {}
    for to in (-0.6, 0.6):
        out = tmp_path / f"to{to:+.1f}.obj"
        args = ["edit", "--checkpoint", str(path), "--mesh", str(mesh), "--attribute", attribute,
                "--to", str(to), "--out", str(out)]  # fmt: skip
        assert cli_main(args) == 0
        value = ridge.predict(read_mesh(out)[0][None])[0, names.index(attribute)]
        landed[to] = np.searchsorted(real, value) / len(real)
    assert landed[0.6] > landed[-0.6], landed  # the right direction
    e = card["sliders"].get(attribute, {}).get("editing")
    if e is not None and e["targets_met"]["edit_to_error"]:  # within its worst edit + 0.1
        bound = max(0.2, e.get("edit_to_max_error", 0.1) + 0.1)
        assert abs(landed[0.6] - 0.8) <= bound and abs(landed[-0.6] - 0.2) <= bound, landed
    for attr, expected in card["sliders"].items():
        got, e = report[attr], expected.get("editing")
        # Whatever the card says, a transfer moves the target towards the reference.
        assert got["transfer"]["mean"] > 0.3, got["transfer"]
        if e is None:
            continue
        met = e["targets_met"]
        if met["spearman_r"]:
            assert got["spearman_r"] >= 0.95 - 0.05, got["spearman_r"]
        if met["transfer_mean"]:
            assert 0.8 <= got["transfer"]["mean"] <= 1.2, got["transfer"]
        if met["edit_to_error"]:
            assert got["edit_to"]["mean_abs_error"] <= 0.2, got["edit_to"]
