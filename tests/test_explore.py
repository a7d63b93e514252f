"""`fascdf explore` (issue 24): the API against the CLI's numbers and messages, its safety,
superseding, then the page in headless Chromium (fascdf.explore.browser; the tests skip,
naming the Debian package, when chromium or chromium-driver is missing).

The compiled blocks of the session (conftest's compiled_dirs) run paper_sim_d2_c's 30 s in
about a quarter of a second, so each run here costs little.
"""
from __future__ import annotations

import json
import re
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser_support import browser_or_skip
from compiled_support import make_tree

from fascdf.cli import main, parser
from fascdf.cli.run import read_request
from fascdf.explore.plots import MAX_POINTS, label_html
from fascdf.explore.save import toml_value
from fascdf.explore.session import Explorer, ExplorerApp
from fascdf.explore.web import serve
from fascdf.sim.figures import envelope
from fascdf.sim.results import read_metrics

ALPHA = "observer.alpha"


@pytest.fixture(scope="module")
def tree(compiled_dirs: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fmus/ with the compiled blocks and a copy of scenarios/ pointing at them."""
    return make_tree(tmp_path_factory.mktemp("explore_tree"), compiled_dirs[2], compiled_dirs[2])


@pytest.fixture(scope="module")
def scenario(tree: Path) -> Path:
    return tree / "scenarios" / "paper_sim_d2_c.toml"


def start_explorer(scenario: Path, out: Path, *options: str, host: str | None = None) -> Any:
    args = parser().parse_args(["explore", str(scenario), "--out", str(out), *options])
    return serve(ExplorerApp(Explorer(read_request(args), out)), host, 0, "--port").start()


@pytest.fixture(scope="module")
def server(scenario: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    web = start_explorer(scenario, tmp_path_factory.mktemp("explore_out"))
    yield web
    web.stop()


def call(url: str, document: Any = None, content_type: str = "application/json",
         headers: dict[str, str] | None = None) -> tuple[int, Any, Any]:
    """(status, body: JSON when it is, else text, the response headers)."""
    data = None if document is None else (document if isinstance(document, bytes) else json.dumps(document).encode())
    request = urllib.request.Request(url, data=data, headers={**({"Content-Type": content_type} if data else {}),
                                                              **(headers or {})})
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            status, body, got = response.status, response.read(), response.headers
    except urllib.error.HTTPError as error:
        status, body, got = error.code, error.read(), error.headers
    if (got.get("Content-Type") or "").startswith("application/json"):
        return status, json.loads(body), got
    return status, body.decode(errors="replace"), got


def cli_run(scenario: Path, out: Path, *options: str) -> dict[str, Any]:
    """`fascdf run` in this process (the same code path as the console), its metrics.json."""
    options = ("--quiet", "--no-figures", "--format", "parquet", *options)   # parquet: the quickest to write
    assert main(["run", str(scenario), "--out", str(out), *options]) == 0
    return read_metrics(out)


@pytest.fixture(scope="module")
def cli_alpha3(scenario: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return cli_run(scenario, tmp_path_factory.mktemp("cli_alpha3") / "run", "--set", f"{ALPHA}=3")


def indexes_of(metrics: dict[str, Any]) -> dict[str, float]:
    return {key: value for key, value in metrics.items() if key != "run"}


def test_api_run_gives_the_cli_indexes(server: Any, cli_alpha3: dict[str, Any]) -> None:
    status, reply, _ = call(server.url + "api/run", {"set": {ALPHA: 3}})
    assert status == 200 and reply["status"] == "completed", reply
    expected = indexes_of(cli_alpha3)
    assert {key: index["value"] for key, index in reply["indexes"].items()} == expected
    assert {key: index["text"] for key, index in reply["indexes"].items()} == {k: f"{v:.6g}" for k, v in
                                                                               expected.items()}
    assert reply["set"] == {ALPHA: "3.0"} and reply["expectations"][0]["check"] == "completed = true"
    assert "figures" not in reply   # only when asked for ("plots": true)


def test_api_refusal_is_the_cli_message_and_keeps_the_run(server: Any, scenario: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    _, good, _ = call(server.url + "api/run", {"set": {ALPHA: 2.5}})
    capsys.readouterr()
    assert main(["run", str(scenario), "--out", str(tmp_path / "x"), "--quiet", "--set", f"{ALPHA}=0.5"]) == 2
    cli_message = capsys.readouterr().err.strip()
    assert cli_message.startswith("error: --set: observer.alpha: 0.5 is below the minimum 1 of alpha")
    status, reply, _ = call(server.url + "api/run", {"set": {ALPHA: "0.5"}})
    assert (status, reply["status"], reply["field"], reply["message"]) == (200, "refused", ALPHA, cli_message)
    assert reply["run"] == good["run"]   # the last good run stays
    _, unknown, _ = call(server.url + "api/run", {"set": {"observer.alhpa": 3}})
    assert unknown["status"] == "refused" and "did you mean alpha" in unknown["message"], unknown


def test_api_refusal_at_initialisation_is_the_cli_message(server: Any, scenario: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """An unobservable disturbance model: the observer refuses it when it initialises (nothing steps)."""
    unobservable = {"observer.S[1]": "1", "observer.S[2]": "0", "observer.W[1,2]": "0", "observer.W[2,1]": "0"}
    capsys.readouterr()
    options = [item for key, value in unobservable.items() for item in ("--set", f"{key}={value}")]
    assert main(["run", str(scenario), "--out", str(tmp_path / "x"), "--quiet", *options]) == 2
    cli_message = capsys.readouterr().err.strip()
    assert "observer (CdfObserverC.fmu) refused it when initialising" in cli_message
    _, reply, _ = call(server.url + "api/run", {"set": unobservable})
    assert (reply["status"], reply["message"]) == ("refused", cli_message)


def test_controls_show_the_preset(scenario: Path, tmp_path: Path) -> None:
    args = parser().parse_args(["explore", str(scenario), "--set", f"{ALPHA}=3", "--set", "plant.d2_shape=sine"])
    explorer = Explorer(read_request(args), tmp_path)
    controls = {c["name"]: c for c in explorer.description()["controls"]}
    assert (controls[ALPHA]["value"], controls[ALPHA]["default"]) == ("3.0", "2.0")
    assert (controls["plant.d2_shape"]["value"], controls["plant.d2_shape"]["default"]) == ("sine", "triangle")


def test_a_newer_request_supersedes_the_run_in_progress(server: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The first run is held at its first progress report until the second request holds its
    ticket; then it must stop there, and the second must run."""
    import fascdf.explore.session as session

    explorer = server.app.explorer
    reported, release = threading.Event(), threading.Event()
    real_run_system = session.run_system

    def held_run_system(system: Any, progress: Any, **options: Any) -> Any:
        def held(done: int, total: int) -> None:
            if not reported.is_set():
                reported.set()
                assert release.wait(30)
            progress(done, total)
        return real_run_system(system, held, **options)

    monkeypatch.setattr(session, "run_system", held_run_system)
    replies: dict[str, Any] = {}
    first = threading.Thread(target=lambda: replies.setdefault("first", explorer.run({ALPHA: "2.2"})))
    first.start()
    assert reported.wait(30)
    tickets = explorer._latest
    second = threading.Thread(target=lambda: replies.setdefault("second", explorer.run({ALPHA: "2.4"})))
    second.start()
    deadline = time.monotonic() + 30
    while explorer._latest == tickets and time.monotonic() < deadline:
        time.sleep(0.001)
    release.set()
    first.join(60)
    second.join(60)
    assert replies["first"] == {"status": "superseded"}
    assert replies["second"]["status"] == "completed" and replies["second"]["set"] == {ALPHA: "2.4"}


def test_only_its_own_files_and_json_posts(server: Any) -> None:
    base = server.url
    assert call(base)[0] == 200 and call(base + "static/plotly.min.js")[0] == 200
    for path in ("static/../../pyproject.toml", "static/%2e%2e/web.py", "files/../../../etc/passwd",
                 "files/%2e%2e/%2e%2e/etc/passwd", "etc/passwd", "api/nothing"):
        assert call(base + path)[0] == 404, path
    assert call(base + "api/run", b'{"set": {}}', content_type="text/plain")[0] == 415  # no cross-site form post
    assert call(base, headers={"Host": "attacker.example"})[0] == 403                   # no DNS rebinding


def test_a_bad_port_is_one_line(scenario: Path, server: Any, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    for port, problem in (("99999", "is not a port"), (str(server.port), "the port is in use")):
        assert main(["explore", str(scenario), "--out", str(tmp_path), "--port", port]) == 2
        error = capsys.readouterr().err.strip()
        assert error.startswith(f"error: --port: {port}: {problem}") and "\n" not in error, error


def test_host_requires_the_token(scenario: Path, tmp_path: Path) -> None:
    web = start_explorer(scenario, tmp_path, host="127.0.0.1")
    try:
        assert "?token=" in web.url and web.token and len(web.token) >= 24
        bare = web.url.split("?")[0]
        assert call(bare)[0] == 403 and call(bare + "api/scenario")[0] == 403
        assert call(bare + "?token=wrong")[0] == 403
        status, _, headers = call(web.url)
        assert status == 200 and "HttpOnly" in headers["Set-Cookie"]
        cookie = headers["Set-Cookie"].split(";")[0]
        status, description, _ = call(bare + "api/scenario", headers={"Cookie": cookie})
        assert status == 200 and description["scenario"] == "paper_sim_d2_c"
    finally:
        web.stop()


def test_controls_come_from_the_fmus(server: Any) -> None:
    _, description, _ = call(server.url + "api/scenario")
    controls = {c["name"]: c for c in description["controls"]}
    alpha = controls[ALPHA]
    assert (alpha["kind"], alpha["unit"], alpha["minimum"], alpha["value"], alpha["default"]) == \
        ("number", "1/s", 1.0, "2.0", "2.0")
    assert controls["plant.d2_shape"]["kind"] == "choice" and "triangle" in controls["plant.d2_shape"]["choices"]
    assert controls["plant.d2_shape"]["value"] == "triangle"
    assert controls["controller.r"]["value"] == "12.0"
    assert controls["observer.W[1,2]"]["group"] == "W"
    assert not [name for name, c in controls.items() if c["variable"] in ("L", "y", "u")]  # no outputs, inputs


def test_the_envelope_keeps_every_bins_extremes_with_or_without_nan() -> None:
    """fascdf.sim.figures.envelope: the NaN-free fast path picks the samples the NaN-aware one does."""
    rng = np.random.default_rng(24)
    times, values = np.arange(300_001) * 1e-4, rng.standard_normal(300_001)
    x, y = envelope(times, values, MAX_POINTS)
    assert MAX_POINTS <= len(x) < 1.2 * MAX_POINTS and np.all(np.diff(x) > 0)
    assert (y.min(), y.max()) == (values.min(), values.max())
    size = -(-len(values) // (MAX_POINTS // 2))   # the bin size envelope takes
    values[int(np.argsort(values[:size])[size // 2])] = np.nan   # neither extreme of the first bin
    assert np.array_equal(envelope(times, values, MAX_POINTS)[0], x)   # the NaN-aware path: the same samples


def test_labels_and_values() -> None:
    assert label_html(r"$\tilde{d}_1$ [rad/s$^2$]") == "d\u0303<sub>1</sub> [rad/s<sup>2</sup>]"
    assert label_html(r"$\hat{\dot{y}}$ <b>") == "y\u0307\u0302 &lt;b&gt;"
    assert label_html(r"$\beta = y - y_d$") == "β = y - y<sub>d</sub>"
    assert [toml_value(v) for v in (3.0, 1e-05, 2, True, 'a"b')] == ["3.0", "1e-05", "2", "true", '"a\\"b"']


# -- the page in headless Chromium ------------------------------------------------------------

@pytest.fixture(scope="module")
def browser() -> Any:
    yield from browser_or_skip()


@pytest.fixture(scope="module")
def page(browser: Any, server: Any) -> Any:
    from fascdf.explore.browser import console_errors, wait_idle

    browser.get(server.url)
    wait_idle(browser, 60, run_other_than=None)
    browser.console = console_errors(browser)
    return browser


def cell_texts(driver: Any, attribute: str = "data-index") -> dict[str, str]:
    from selenium.webdriver.common.by import By

    return {cell.get_attribute(attribute): cell.text for cell in driver.find_elements(By.CSS_SELECTOR,
                                                                                      f"td[{attribute}]")}


def type_value(driver: Any, name: str, text: str) -> str:
    """Type `text` into the control `name` as a user does; the run number shown before."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    before = driver.execute_script("return document.body.dataset.run || ''")
    field = driver.find_element(By.NAME, name)
    field.send_keys(Keys.CONTROL, "a")
    field.send_keys(text)
    return before


def test_page_loads_without_console_errors(page: Any, server: Any) -> None:
    from selenium.webdriver.common.by import By

    assert page.console == []
    _, description, _ = call(server.url + "api/scenario")
    names = [e.get_attribute("name") for e in page.find_elements(By.CSS_SELECTOR, "#parameters [name]")]
    assert names == [c["name"] for c in description["controls"]]
    assert page.find_element(By.NAME, "plant.d2_shape").tag_name == "select"
    assert set(cell_texts(page)) == {"rmse_beta", "rmse_delta", "rmse_d1", "G_u"}
    assert len(page.find_elements(By.CSS_SELECTOR, ".figure .main-svg")) >= 6   # plotly drew every figure
    assert page.find_element(By.CSS_SELECTOR, "#expectations li").get_attribute("data-passed") == "true"


def test_alpha_3_shows_the_cli_indexes(page: Any, cli_alpha3: dict[str, Any]) -> None:
    from fascdf.explore.browser import console_errors, wait_idle

    before = type_value(page, ALPHA, "3")
    wait_idle(page, 60, run_other_than=before)
    assert cell_texts(page) == {key: f"{value:.6g}" for key, value in indexes_of(cli_alpha3).items()}
    assert console_errors(page) == []


def test_a_refused_value_shows_the_message_and_keeps_the_run(page: Any) -> None:
    from selenium.webdriver.common.by import By

    from fascdf.explore.browser import wait_idle

    before = type_value(page, ALPHA, "2.5")
    wait_idle(page, 60, run_other_than=before)
    shown, run = cell_texts(page), page.execute_script("return document.body.dataset.run")
    type_value(page, ALPHA, "0.5")
    wait_idle(page, 60)
    message = page.find_element(By.CSS_SELECTOR, f'.message[data-for="{ALPHA}"]').text
    assert message.startswith("error: --set: observer.alpha: 0.5 is below the minimum 1 of alpha; give alpha >= 1")
    assert page.find_element(By.NAME, ALPHA).get_attribute("aria-invalid") == "true"
    assert cell_texts(page) == shown and page.execute_script("return document.body.dataset.run") == run


def test_pin_shows_the_change_in_percent(page: Any) -> None:
    from selenium.webdriver.common.by import By

    from fascdf.explore.browser import wait_idle

    wait_idle(page, 60, run_other_than=type_value(page, ALPHA, "2"))
    page.find_element(By.ID, "pin").click()
    pinned = cell_texts(page)
    wait_idle(page, 60, run_other_than=type_value(page, ALPHA, "4"))
    now = cell_texts(page)
    assert cell_texts(page, "data-pinned") == pinned and now != pinned
    changes = cell_texts(page, "data-change")
    for key in now:   # the page's change is of the full values; these are rounded to 6 digits (< 1e-3 %)
        a, b = float(now[key]), float(pinned[key])
        assert re.fullmatch(r"[+-]\d+\.\d\d%", changes[key]), changes
        assert abs(float(changes[key][:-1]) - (a - b) / b * 100) <= 0.005 + 1e-3, (key, changes[key])
    assert len(page.find_elements(By.CSS_SELECTOR, ".figure .scatter")) > 12   # the pinned curves drawn too
    page.find_element(By.ID, "unpin").click()


def test_save_round_trips(page: Any, server: Any, tmp_path: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    from fascdf.explore.browser import wait_idle

    wait_idle(page, 60, run_other_than=type_value(page, ALPHA, "3"))
    shown = cell_texts(page)
    type_value(page, "save-name", "alpha3")   # in place of the name proposed
    page.find_element(By.ID, "save").click()
    result = page.find_element(By.ID, "save-result")
    WebDriverWait(page, 120, 0.05).until(lambda d: result.get_attribute("data-state") in ("saved", "refused"))
    assert result.get_attribute("data-state") == "saved", result.text
    saved_toml = Path(result.get_attribute("data-scenario-file"))
    saved_folder = Path(result.get_attribute("data-results"))
    assert saved_toml == server.app.explorer.out.absolute() / "alpha3.toml"
    text = saved_toml.read_text()
    assert 'extends = "' in text and "alpha = 3.0" in text and "[components.observer.parameters]" in text
    saved = read_metrics(saved_folder)
    assert saved["run"]["completed"] and (saved_folder / "signals.csv").is_file()
    assert sorted(p.name for p in (saved_folder / "figures").iterdir())[0] == "fig2_link_angle.png"
    rerun = cli_run(saved_toml, tmp_path / "rerun")
    assert indexes_of(rerun) == indexes_of(saved)   # `fascdf run` of the saved scenario: the same indexes
    assert {key: f"{value:.6g}" for key, value in indexes_of(rerun).items()} == shown
    assert rerun["run"]["scenario"] == "alpha3" and rerun["run"]["parameters"] == saved["run"]["parameters"]
    status, body, _ = call(server.url + "files/alpha3.toml")
    assert status == 200 and body == text
