"""The scene viewer's page: one self-contained HTML file (``cftraj view``).

Hand-written canvas drawing and about 220 lines of plain JavaScript, no library
(``assets/view.js``, ``assets/view.css``, inlined into the page): a page
for 50 agents and three models is a few hundred kilobytes, opens offline in any
browser, and fetches nothing (there is no URL in it).  Drawn in metres with equal axes:
zoom with the wheel, pan by dragging, double-click to fit; a time slider and a play
button over history and future; agents as boxes (vehicles) or discs (pedestrians) at
the collision metric's size; the history, the true future, each model's mean, its
1σ/2σ ellipses per step and its samples (toggles); collisions marked where and when
they first happen, by kind; hovering an agent shows its id, speed, ADE and FDE.

The page exposes ``window.cftrajView`` (the state, and what the last drawing put where)
for the browser test.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from cftraj.io import atomic_path

_ASSETS = Path(__file__).with_name("assets")


def _asset(name: str) -> str:
    return (_ASSETS / name).read_text(encoding="utf-8")


_BODY = """<div id="side">
<h1 id="title"></h1><div id="source" class="muted"></div>
<h2>Window</h2><select id="pick"></select><div id="about" class="muted"></div>
<h2>Models</h2><div id="models"></div>
<h2>Show</h2>
<label><input type="checkbox" id="truth" checked><span class="sw" style="background:#d62728">
</span>true future</label>
<label><input type="checkbox" id="ellipses" checked>1σ and 2σ ellipses</label>
<label><input type="checkbox" id="samples" checked>samples</label>
<h2>Collisions</h2>
<div class="muted">✕ prediction vs prediction, ◇ prediction vs true neighbours,
○ true futures; bold once they have happened; click one to go there</div>
<div id="hits"></div>
<h2>How to</h2><div class="muted">Wheel: zoom. Drag: pan. Double-click: fit.
Blue: history. Red: true future. Dashed: a model's mean.</div>
</div>
<div id="main"><div id="bar"><button id="play">play</button>
<input type="range" id="time" step="1"><span id="clock"></span></div>
<div id="wrap"><canvas id="view"></canvas><div id="tip"></div></div></div>"""


def page_html(data: dict[str, Any]) -> str:
    """The page of :func:`cftraj.viz.scene_view.page_data`'s ``data``, self-contained."""
    payload = json.dumps(data, allow_nan=False, separators=(",", ":"))
    # JSON inside a script element: "</" would end it early.
    payload = payload.replace("</", "<\\/")
    title = html.escape(str(data.get("title", "cftraj view")))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">\n'
        f"<title>{title}</title>\n<style>\n{_asset('view.css')}</style></head>\n<body>\n"
        f"{_BODY}\n"
        f'<script type="application/json" id="cftraj-data">{payload}</script>\n'
        f"<script>\n{_asset('view.js')}</script>\n</body></html>\n"
    )


def write_page(data: dict[str, Any], path: str | Path) -> Path:
    """Write the page atomically (a file already there is replaced only when done)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(page_html(data), encoding="utf-8")
    return path
