"""Headless Debian Chromium for the browser tests, driven by Playwright.

Skipped only where the browser is absent (``make test`` installs Debian's chromium);
``RANK3DGAN_CHROMIUM`` names another binary.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("RANK3DGAN_CHROMIUM", "/usr/bin/chromium")
FLAGS = [  # with --headless, which Playwright's headless=True adds
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]

needs_chromium = pytest.mark.skipif(
    shutil.which(CHROMIUM) is None,
    reason=f"Chromium is absent ({CHROMIUM}); `make test` installs Debian's chromium",
)


@contextlib.contextmanager
def chromium_page(profile: Path, **options: Any) -> Iterator[Any]:
    """A Playwright page in a fresh Chromium profile (``options`` go to the context).

    The default timeout is 60 s: on two busy cores headless Chromium renders WebGL in software,
    and one key press on a viewer slider took 1-3 s, the first up to 11 s (measured).
    """
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS, **options
        )
        context.set_default_timeout(60_000)
        try:
            yield context.new_page()
        finally:
            context.close()
