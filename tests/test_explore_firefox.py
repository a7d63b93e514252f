"""The explorer's page in Firefox (issue 24: "the page works in current Chromium and Firefox").

tests/test_explore.py drives the page in headless Chromium through Selenium; here the same
page runs in Debian's Firefox ESR, driven over Marionette (tests/firefox_support.py): it loads
without a console error, draws every figure, shows the CLI's indexes, and typing
observer.alpha = 3 shows the CLI's indexes for `--set observer.alpha=3`.
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from compiled_support import make_tree
from firefox_support import Firefox, firefox_or_skip
from test_explore import ALPHA, cli_run, indexes_of, start_explorer


@pytest.fixture(scope="module")
def scenario(compiled_dirs: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    tree = make_tree(tmp_path_factory.mktemp("firefox_tree"), compiled_dirs[2], compiled_dirs[2])
    return tree / "scenarios" / "paper_sim_d2_c.toml"


@pytest.fixture(scope="module")
def firefox() -> Iterator[Firefox]:
    yield from firefox_or_skip()


@pytest.fixture(scope="module")
def server(scenario: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    web = start_explorer(scenario, tmp_path_factory.mktemp("firefox_out"))
    yield web
    web.stop()


def shown_indexes(firefox: Firefox) -> dict[str, str]:
    return dict(firefox.script("return Array.from(document.querySelectorAll('td[data-index]'))"
                               ".map(cell => [cell.dataset.index, cell.textContent])"))


def test_the_page_works_in_firefox(firefox: Firefox, server: Any, scenario: Path, tmp_path: Path) -> None:
    firefox.get(server.url)
    firefox.wait_idle()
    base = cli_run(scenario, tmp_path / "base")
    assert shown_indexes(firefox) == {key: f"{value:.6g}" for key, value in indexes_of(base).items()}
    assert firefox.script("return document.querySelectorAll('.figure .main-svg').length") >= 6
    before = firefox.script("return document.body.dataset.run || ''")
    firefox.type_into(ALPHA, "3")
    firefox.wait_idle(run_other_than=before)
    alpha3 = cli_run(scenario, tmp_path / "alpha3", "--set", f"{ALPHA}=3")
    assert shown_indexes(firefox) == {key: f"{value:.6g}" for key, value in indexes_of(alpha3).items()}
    assert firefox.page_errors() == [], firefox.log.read_text()[-3000:]
    print(f"Firefox {firefox.capabilities.get('browserVersion')}")
