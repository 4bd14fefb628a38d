"""The labelling page in a real headless browser (Debian's Chromium driven by Playwright): answer by
key, undo, reload and find the same pair, turn both pictures together, and find in the answers
file exactly what was pressed, under the page's labeller id.

Skipped only where /usr/bin/chromium is absent (``make test`` installs it with apt-get).
"""

from __future__ import annotations

import pytest

from chromium import chromium_page, needs_chromium
from rank3dgan.labels import LabelSession, read_answers
from rank3dgan.labels.pictures import MeshPictures
from rank3dgan.labels.server import start_label_server

pytestmark = needs_chromium


@pytest.fixture
def server(label_data, tmp_path):
    session = LabelSession(label_data, "weight", tmp_path / "answers.csv")
    pictures = MeshPictures.for_dataset(session.dataset, size=160)
    server = start_label_server(session, pictures=pictures)
    yield server
    server.stop()
    session.close()


@pytest.fixture
def page(tmp_path):
    with chromium_page(tmp_path / "profile", viewport={"width": 1100, "height": 800}) as page:
        yield page


def settled(page, other_than: str | None = None) -> dict:
    """Wait until no request is in flight and the pictures show the pending pair (a pair other
    than ``other_than``); returns what the page shows."""
    page.wait_for_function(
        """(old) => document.body.dataset.busy === "0" && document.body.dataset.pair
                    && document.body.dataset.pair !== old""",
        arg=other_than,
    )
    return page.evaluate(
        """() => {
            const [left, right] = ["left-view", "right-view"].map(
                (id) => document.querySelector(`#${id} img`));
            return {
                pair: document.body.dataset.pair,
                labeller: document.body.dataset.labeller,
                stored: sessionStorage.getItem("rank3dgan-label-labeller"),
                meshes: [Number(left.dataset.mesh), Number(right.dataset.mesh)],
                azimuths: [left.dataset.azimuth, right.dataset.azimuth],
                sources: [left.src, right.src],
                loaded: left.complete && right.complete && left.naturalWidth > 0,
                message: document.getElementById("message").textContent,
            };
        }"""
    )


def pending(server, labeller: str) -> tuple[str, int, int]:
    """The session's pending (pair id, left, right) for a labeller."""
    pair, left, right, _ = server.session.pending[labeller]
    return pair, left, right


def test_answer_undo_reload_and_turn_in_chromium(server, page):
    page.goto(server.url)
    shown = settled(page)
    labeller = shown["labeller"]
    assert labeller and shown["stored"] == labeller and shown["loaded"]
    assert page.locator("h1").inner_text() == "Which is more weight?"
    assert (shown["pair"], *shown["meshes"]) == pending(server, labeller)

    expected = []  # (left, right, answer) as pressed

    def press(key: str, answer: str | None) -> dict:
        nonlocal shown
        before = shown
        page.keyboard.press(key)
        if answer is not None:
            expected.append((*before["meshes"], answer))
        shown = settled(page, other_than=before["pair"])
        assert (shown["pair"], *shown["meshes"]) == pending(server, labeller)
        return shown

    press("1", "left")
    press("ArrowRight", "right")
    last = shown["meshes"]
    press("s", "same")
    press("z", None)  # undo: the pair just answered is asked again
    assert shown["meshes"] == last and "taken back" in shown["message"]
    expected.pop()
    progress = page.locator("#progress").inner_text()
    assert progress == server.session.progress()["text"] and progress.startswith("2 answers")

    # A reload keeps the labeller and its pending pair.
    before = shown
    page.reload()
    shown = settled(page)
    assert shown["labeller"] == labeller and shown["pair"] == before["pair"]
    assert shown["meshes"] == before["meshes"]

    # Turning moves both pictures to one azimuth: by key, then by dragging the right picture.
    page.keyboard.press("d")
    page.wait_for_function("document.body.dataset.azimuth === '345'")
    shown = settled(page)
    assert shown["azimuths"] == ["345", "345"]
    assert all("az=345&" in source for source in shown["sources"])
    box = page.locator("#right-view").bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 20, y)
    page.mouse.down()
    page.mouse.move(box["x"] + 120, y, steps=5)  # 100 px to the right: 60 degrees
    page.mouse.up()
    page.wait_for_function("document.body.dataset.azimuth === '285'")
    shown = settled(page)
    assert shown["azimuths"] == ["285", "285"] and "az=285&" in shown["sources"][0]

    press("x", "unsure")
    press("2", "right")
    # Two key presses at once (a bounce): one answer only, the second is ignored while busy.
    before = shown
    page.evaluate(
        """() => { for (let i = 0; i < 2; i++)
                       document.dispatchEvent(new KeyboardEvent("keydown", {key: "3"})); }"""
    )
    expected.append((*before["meshes"], "same"))
    shown = settled(page, other_than=before["pair"])
    page.keyboard.press("4")
    expected.append((*shown["meshes"], "unsure"))
    settled(page, other_than=shown["pair"])

    answers = read_answers(server.session.file.path)
    assert set(answers.labeller) == {labeller}
    assert list(zip(answers.left.tolist(), answers.right.tolist(), answers.answer)) == expected
    assert answers.undone == 1
