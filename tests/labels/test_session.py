"""A labelling session: the simulated labeller's answers reach the answers file and the scorer;
undo marks the file and re-asks the pair; a session resumes from its file; pairs stay on one
side of the mesh split; bad requests are refused with a clear message."""

from __future__ import annotations

import numpy as np
import pytest

from rank3dgan.labels import (
    AnswersError,
    AnswersFile,
    LabelError,
    LabelSession,
    SimulatedLabeller,
    hidden_values,
    read_answers,
)
from rank3dgan.labels.scorer import spearman


@pytest.fixture(scope="module")
def data(build_once):
    """120 anny-body-lite meshes (muscle is a hidden parameter: nothing ranks it)."""
    from rank3dgan.data import prepare_dataset

    def make(folder):
        prepare_dataset("anny-body-lite", folder / "data", n_meshes=120, n_pairs=20, seed=0)

    return build_once("label-session-data", make) / "data"


def test_simulated_answers_reach_the_file_and_the_scorer(data, tmp_path):
    out = tmp_path / "answers.csv"
    session = LabelSession(data, "athletic", out, seed=0)
    muscle = hidden_values(session.dataset, "muscle")
    before = session.scores().copy()
    SimulatedLabeller(muscle, flip=0.0).run(session, 120)
    session.close()
    answers = read_answers(out, len(session.dataset))
    assert len(answers) == 120 and set(answers.labeller) == {"simulated"}
    # every answer is the truth (no flips) about the pair shown
    truth = np.where(muscle[answers.left] > muscle[answers.right], "left", "right")
    assert list(answers.answer) == list(truth)
    # the scorer learnt the hidden order from them (it knew nothing before)
    assert np.allclose(before, 0)
    assert spearman(session.scores(), muscle) > 0.8
    # no pair crosses the mesh split, none is asked twice
    split = session.dataset.mesh_split
    assert (split[answers.left] == split[answers.right]).all()
    assert (split[answers.left] == 1).sum() == 12  # the held-out share, 10%
    keys = set(
        zip(np.minimum(answers.left, answers.right), np.maximum(answers.left, answers.right))
    )
    assert len(keys) == 120


def test_undo_marks_the_file_and_asks_the_pair_again_and_resume_goes_on(data, tmp_path):
    out = tmp_path / "answers.csv"
    session = LabelSession(data, "athletic", out, seed=1)
    q1 = session.next_pair("ann")
    assert session.next_pair("ann")["pair"] == q1["pair"]  # pending until answered
    q2 = session.answer("ann", q1["pair"], "left")
    q3 = session.answer("ann", q2["pair"], "same")
    back = session.undo("ann")
    assert (back["left"], back["right"]) == (q2["left"], q2["right"])
    with pytest.raises(LabelError, match="not the question shown"):
        session.answer("ann", q3["pair"], "left")
    session.answer("ann", back["pair"], "right")
    session.close()
    rows = out.read_text().splitlines()
    assert rows[0] == "seq,time,labeller,attribute,left,right,answer,undoes"
    assert [r.split(",")[6] for r in rows[1:]] == ["left", "same", "undo", "right"]
    assert rows[3].split(",")[7] == "2"
    live = read_answers(out)
    assert list(live.answer) == ["left", "right"] and live.undone == 1
    # a torn last row (killed mid-write) is cut off on resume; numbering goes on
    with open(out, "a") as f:
        f.write("5,1.0,ann,athletic,3,4,le")
    again = LabelSession(data, "athletic", out, seed=1)
    assert again.progress()["answers"] == 2
    q = again.next_pair("bob")
    assert (min(q["left"], q["right"]), max(q["left"], q["right"])) not in {
        (min(a, b), max(a, b)) for a, b in zip(live.left, live.right, strict=True)
    }
    again.answer("bob", q["pair"], "unsure")
    again.close()
    assert read_answers(out).seq.tolist() == [1, 4, 5]


def test_bad_requests_are_refused_clearly(data, tmp_path):
    session = LabelSession(data, "athletic", tmp_path / "a.csv")
    q = session.next_pair("ann")
    with pytest.raises(LabelError, match="not one of"):
        session.answer("ann", q["pair"], "bigger")
    with pytest.raises(LabelError, match="labeller id"):
        session.next_pair("ann; rm -rf /")
    with pytest.raises(LabelError, match="nothing to undo"):
        session.undo("ann")
    session.close()
    with pytest.raises(LabelError, match="must be a word"):
        LabelSession(data, "more athletic", tmp_path / "b.csv")
    other = tmp_path / "other.csv"
    with AnswersFile(other) as f:
        f.append("ann", "weight", 1, 2, "left")
    with pytest.raises(LabelError, match="holds answers about"):
        LabelSession(data, "athletic", other)
    (tmp_path / "notes.csv").write_text("name,value\na,1\n")
    with pytest.raises(AnswersError, match="not an answers file"):
        LabelSession(data, "athletic", tmp_path / "notes.csv")


def test_two_labellers_get_different_pending_pairs(data, tmp_path):
    session = LabelSession(data, "athletic", tmp_path / "a.csv", strategy="random")
    a, b = session.next_pair("ann"), session.next_pair("bob")
    assert {a["left"], a["right"]} != {b["left"], b["right"]}
    session.answer("bob", b["pair"], "left")
    assert session.next_pair("ann")["pair"] == a["pair"]
    assert session.progress()["labellers"] == 1
    session.close()


@pytest.mark.parametrize("strategy", ["active", "random"])
def test_upcoming_names_the_pair_that_answer_then_draws(data, tmp_path, strategy):
    session = LabelSession(data, "athletic", tmp_path / "a.csv", strategy=strategy, seed=2)
    muscle = hidden_values(session.dataset, "muscle")
    SimulatedLabeller(muscle).run(session, 30)  # past the random warm-up
    q = session.next_pair("simulated")
    for said in ("left", "right", "left", "left", "right"):
        upcoming = session.upcoming("simulated")
        asked = set(session.chooser.asked)
        # one pair per answer it may get (the same pair twice where the answer cannot change
        # it: a held-out or exploring question)
        assert 2 <= len(upcoming) <= (4 if strategy == "active" else 2)
        assert session.chooser.asked == asked  # looking ahead records nothing
        q = session.answer("simulated", q["pair"], said)
        assert {q["left"], q["right"]} <= set(upcoming)
    session.close()
