"""cftraj view's page in headless Chromium (Debian's ``chromium``, driven by Playwright):
it draws, the slider moves the agents, and the known collision of the constructed scene
is marked where and when it happens.

Skipped, saying why, where no browser or no Playwright is installed; CI sets
``CFTRAJ_REQUIRE_BROWSER=1``, which turns the skip into a failure.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from cftraj.cli import main
from tests.viz._scenes import AGENT_A, COLLISION_STEP, DT, head_on_tracks

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def _browser() -> str:
    """The browser's path, or skip (fail where CI requires it)."""
    found = next((shutil.which(b) for b in BROWSERS if shutil.which(b)), None)
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        why = "no Playwright (pip install -e '.[dev]')"
    else:
        why = None if found else f"no browser on PATH (any of {', '.join(BROWSERS)})"
    if why is None:
        return str(found)
    if os.environ.get("CFTRAJ_REQUIRE_BROWSER") == "1":
        pytest.fail(f"CFTRAJ_REQUIRE_BROWSER=1 but {why}")
    pytest.skip(f"{why}: the viewer's browser test needs Debian's chromium")


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    browser_path = _browser()
    from playwright.sync_api import sync_playwright

    tmp = tmp_path_factory.mktemp("view")
    out = tmp / "scene.html"
    tracks = head_on_tracks(tmp / "tracks.csv")
    assert main(["view", "--model", "cv", "--input", str(tracks), "--dt", str(DT),
                 "--out", str(out)]) == 0  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        # Offline: any request the page made to the network would be aborted and counted.
        context = browser.new_context(viewport={"width": 1200, "height": 800})
        requests: list[str] = []
        context.route("**/*", lambda route: _only_the_page(route, out, requests))
        page = context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(out.as_uri())
        page.wait_for_function("Number(document.body.dataset.drawn) >= 1", timeout=10_000)
        yield page, errors, requests
        browser.close()


def _only_the_page(route, out: Path, requests: list[str]) -> None:  # noqa: ANN001
    if route.request.url == out.as_uri():
        route.continue_()
    else:
        requests.append(route.request.url)
        route.abort()


def _agent(page, agent_id: int, model: str | None) -> dict:  # noqa: ANN001
    drawn = page.evaluate("window.cftrajView.state.drawn.agents")
    return next(d for d in drawn if d["id"] == agent_id and d["model"] == model)


def _ink(page, x: float, y: float, r: int = 3) -> int:  # noqa: ANN001
    """Pixels around world point (x, y) that are not the background."""
    return page.evaluate(
        """([x, y, r]) => { const v = window.cftrajView, c = document.getElementById('view');
        const [u, w] = v.px([x, y]);
        const d = c.getContext('2d').getImageData(Math.round(u) - r, Math.round(w) - r,
                                                  2 * r + 1, 2 * r + 1).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0 &&
          (d[i] < 240 || d[i + 1] < 240 || d[i + 2] < 240)) n++; return n; }""",
        [x, y, r],
    )


def test_the_page_draws_offline_without_errors(page) -> None:  # noqa: ANN001
    p, errors, requests = page
    assert not errors and not requests
    inked = p.evaluate(
        """() => { const c = document.getElementById('view');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++; return n; }"""
    )
    assert inked > 1000
    # At the last observed step, A is at (-4, 0) and drawn there.
    a = _agent(p, AGENT_A, None)
    assert (a["x"], a["y"]) == (-4.0, 0.0) and _ink(p, -4.0, 0.0) > 0


def test_the_slider_moves_the_agents(page) -> None:  # noqa: ANN001
    p, _, _ = page
    h = p.evaluate("window.cftrajView.data.n_hist")
    p.fill("#time", str(h + 1))  # one second ahead: 2 steps of 0.5 s
    assert p.evaluate("window.cftrajView.state.t") == h + 1
    a = _agent(p, AGENT_A, "cv")
    assert (a["x"], a["y"]) == (-3.0, 0.0)
    assert "+1.0 s" in p.inner_text("#clock")
    p.fill("#time", "0")
    assert _agent(p, AGENT_A, None)["x"] == -7.0  # the history's first point


def test_the_known_collision_is_marked_where_and_when_it_happens(page) -> None:  # noqa: ANN001
    p, _, _ = page
    h = p.evaluate("window.cftrajView.data.n_hist")

    def markers() -> list[dict]:
        return [m for m in p.evaluate("window.cftrajView.state.drawn.markers")
                if m["kind"] == "pred_pred"]  # fmt: skip

    p.fill("#time", str(h + COLLISION_STEP - 1))
    before = markers()
    assert {(m["step"], m["x"], m["y"]) for m in before} == {(COLLISION_STEP, 0.0, 0.0)}
    assert not any(m["shown"] for m in before)  # drawn faint: not yet happened
    p.fill("#time", str(h + COLLISION_STEP))
    assert all(m["shown"] for m in markers()) and len(markers()) == 2
    assert _ink(p, 0.0, 0.0, r=6) > 10
    # The side list names it and jumps there.
    p.fill("#time", "0")
    p.click("#hits div >> text=pred-pred")
    assert p.evaluate("window.cftrajView.state.t") == h + COLLISION_STEP
    assert "+4.0 s" in p.inner_text("#hits")
