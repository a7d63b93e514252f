"""Headless Chromium for the page tests (tests/test_explore.py, tests/test_monitor.py)."""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


def browser_or_skip() -> Iterator[Any]:
    """A headless Chromium for a module's tests (a skip naming the missing package), quit after."""
    from fascdf.explore.browser import BrowserMissing, start_browser

    try:
        driver = start_browser()
    except BrowserMissing as missing:
        pytest.skip(str(missing))
    try:
        yield driver
    finally:
        driver.quit()
