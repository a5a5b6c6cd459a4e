"""The page: one self-contained HTML file with plotly.js embedded, the figures and their cursor.

Everything a browser needs is in the file (no network: the page opens
offline, from an e-mail or a CI artefact). The figures are drawn by
plotly.js, the bundle the ``plotly`` Python package ships; the script at the
end of the page ties the arm's time slider to a vertical cursor on every
time axis, and a click on a trace moves the arm to that instant.
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imptune.report.figures import Figure

#: significant digits of the numbers on the page (a 1 ms step at 100 s still shows)
DIGITS = 7


def _number(v: float) -> str:
    return f"{v:.{DIGITS}g}" if math.isfinite(v) else "null"


def to_js(obj) -> str:
    """JSON of the figure dictionaries, arrays at :data:`DIGITS` digits, NaN as ``null``."""
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "iub":
            return json.dumps(obj.tolist())
        if obj.ndim > 1:
            return "[" + ",".join(to_js(row) for row in obj) + "]"
        return "[" + ",".join(map(_number, obj.astype(float).tolist())) + "]"
    if isinstance(obj, dict):
        return "{" + ",".join(f"{json.dumps(str(k))}:{to_js(v)}" for k, v in obj.items()) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(to_js(v) for v in obj) + "]"
    if isinstance(obj, (bool, np.bool_)) or obj is None:
        return json.dumps(None if obj is None else bool(obj))
    if isinstance(obj, (int, np.integer)):
        return str(int(obj))
    if isinstance(obj, (float, np.floating)):
        return _number(float(obj))
    return json.dumps(str(obj))


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


@dataclass
class Page:
    """A report page: a title, blocks of HTML and figures in order, and a footer note."""

    title: str
    blocks: list[str | Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: seconds after which the browser reloads the page (a live view); None: never
    refresh: int | None = None

    def add(self, *blocks: str | Figure) -> Page:
        self.blocks.extend(blocks)
        return self

    @property
    def figures(self) -> list[Figure]:
        return [b for b in self.blocks if isinstance(b, Figure)]


def plotly_js() -> tuple[str, str]:
    """plotly.js (minified) as shipped by the ``plotly`` package, and its version."""
    from plotly.offline import get_plotlyjs

    try:
        from plotly.offline.offline import get_plotlyjs_version

        version = get_plotlyjs_version()
    except ImportError:  # pragma: no cover - older plotly
        version = "?"
    return get_plotlyjs(), version


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:0;color:#1d2430;
background:#f6f7f9}
main{max-width:1180px;margin:0 auto;padding:16px 24px 40px;background:white}
h1{font-size:1.45em;margin:.3em 0 .2em}h2{font-size:1.15em;margin:1.4em 0 .4em;
border-bottom:1px solid #e3e6ea;padding-bottom:.2em}h3{font-size:1em;margin:1em 0 .3em}
.verdicts{display:flex;flex-wrap:wrap;gap:10px;margin:.6em 0}
.verdict{border:1px solid #d8dce2;border-radius:6px;padding:6px 12px;min-width:140px}
.verdict .k{font-size:.78em;color:#5b6472;text-transform:uppercase;letter-spacing:.03em}
.verdict .v{font-size:1.05em;font-weight:600}
.pass{background:#e7f6ec;border-color:#9fd8b1}.fail{background:#fdeaea;border-color:#efa5a5}
.neutral{background:#f1f3f5}
.warning{background:#fff6e0;border-left:4px solid #e0a800;padding:6px 10px;margin:6px 0}
.note{color:#5b6472;font-size:.9em}
table{border-collapse:collapse;font-size:.88em;margin:.4em 0}
td,th{border:1px solid #e0e3e8;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f3f5f7}td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.fail td{background:#fdf1f1}tr.pass td:nth-child(2){color:#17803d}
.figure{width:100%;margin:6px 0 14px}
footer{margin-top:2em;color:#5b6472;font-size:.85em;border-top:1px solid #e3e6ea;padding-top:.6em}
"""

#: ties the arm's slider and play button to the cursor of every time axis, and a click on a
#: time axis back to the arm; exposes the figures as ``window.imptuneReport`` for tests
SCRIPT = """
(function(){
const figs = FIGURES, divs = {};
let arm = null, armTimes = null, frameNames = [], frameT = [];
function setTime(t){
  if (t === undefined || t === null) return;
  for (const f of figs){
    if (f.cursor === null) continue;
    const u = {}; u[`shapes[${f.cursor}].x0`] = t; u[`shapes[${f.cursor}].x1`] = t;
    Plotly.relayout(divs[f.id], u);
  }
}
function nearest(t){
  let best = 0;
  for (let k = 0; k < frameT.length; k++)
    if (Math.abs(frameT[k] - t) < Math.abs(frameT[best] - t)) best = k;
  return frameNames[best];
}
const ready = figs.map(f => {
  const div = document.getElementById(f.id); divs[f.id] = div;
  return Plotly.newPlot(div, {data: f.data, layout: f.layout, frames: f.frames,
                              config: {responsive: true, displaylogo: false}}).then(() => {
    if (f.times){
      arm = div; armTimes = f.times; frameNames = Object.keys(f.times);
      frameT = frameNames.map(n => f.times[n]);
      div.on('plotly_animatingframe', e => setTime(armTimes[e.name]));
      div.on('plotly_sliderchange', e => setTime(armTimes[e.step.args[0][0]]));
    }
  });
});
window.imptuneReport = {divs: divs, ready: Promise.all(ready).then(() => {
  for (const f of figs){
    if (f.cursor === null || !arm) continue;
    divs[f.id].on('plotly_click', e => {
      if (!e.points.length) return;
      Plotly.animate(arm, [nearest(e.points[0].x)], {mode: 'immediate',
        frame: {duration: 0, redraw: true}, transition: {duration: 0}});
    });
  }
  return true;
})};
})();
"""


def render(page: Page) -> tuple[str, dict[str, int]]:
    """The page's HTML and its sizes in bytes (``plotly_js``, ``data``, ``total``)."""
    js, version = plotly_js()
    body = []
    for b in page.blocks:
        if isinstance(b, Figure):
            body.append(f'<div id="{esc(b.id)}" class="figure" style="height:{b.height}px"></div>')
        else:
            body.append(b)
    figures = "[" + ",".join(to_js(f.spec()) for f in page.figures) + "]"
    figures = figures.replace("</", "<\\/")  # no text on the page can end the script early
    head = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        + ("" if page.refresh is None else f'<meta http-equiv="refresh" content="{page.refresh}">')
        + f"<title>{esc(page.title)}</title><style>{CSS}</style>\n"
        f"<script>/* plotly.js {esc(version)}, embedded: the page needs no network */\n"
    )
    middle = "\n</script></head><body><main>\n" + "\n".join(body)
    data_bytes = len(figures.encode()) + len(middle.encode())
    footer = "".join(f'<p class="note">{n}</p>' for n in page.notes)
    size_note = (
        f"<p>This page: {len(js.encode()) / 1e6:.1f} MB of plotly.js {esc(version)} (embedded, "
        f"so the file opens offline) and {data_bytes / 1e3:.0f} kB of figures and text.</p>"
    )
    tail = (
        f"\n<footer>{footer}{size_note}</footer></main>\n"
        f"<script>\nconst FIGURES = {figures};\n{SCRIPT}</script>\n</body></html>\n"
    )
    text = head + js + middle + tail
    sizes = {"plotly_js": len(js.encode()), "data": data_bytes, "total": len(text.encode())}
    return text, sizes


def write(page: Page, path: str | Path) -> tuple[Path, dict[str, int]]:
    """Write the page to ``path`` (a file in a staging folder: moved into place whole)."""
    text, sizes = render(page)
    path = Path(path)
    path.write_text(text, encoding="utf-8")
    return path, sizes


# -- HTML pieces the pages share ---------------------------------------------------------------
def verdict_box(key: str, value: str, kind: str = "neutral") -> str:
    return (
        f'<div class="verdict {kind}"><div class="k">{esc(key)}</div>'
        f'<div class="v">{esc(value)}</div></div>'
    )


def verdicts(*boxes: str) -> str:
    return '<div class="verdicts">' + "".join(boxes) + "</div>"


def kind_of(verdict: str) -> str:
    if verdict.startswith("PASS"):
        return "pass"
    if verdict.startswith("FAIL"):
        return "fail"
    return "neutral"


def warnings_html(warnings: list[str], label: str = "Warning") -> str:
    return "".join(f'<div class="warning"><b>{esc(label)}:</b> {esc(w)}</div>' for w in warnings)


def fmt(v: object) -> str:
    if isinstance(v, (float, np.floating)):
        return "-" if not math.isfinite(float(v)) else f"{float(v):.6g}"
    return str(v)


def table(header: list[str], rows: list[list[object]], classes: list[str] | None = None) -> str:
    out = ["<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>"]
    for k, row in enumerate(rows):
        cls = f' class="{classes[k]}"' if classes else ""
        cells = "".join(
            f'<td class="num">{esc(fmt(c))}</td>'
            if isinstance(c, (int, float, np.number)) and not isinstance(c, bool)
            else f"<td>{esc(fmt(c))}</td>"
            for c in row
        )
        out.append(f"<tr{cls}>{cells}</tr>")
    return "".join(out) + "</table>"


def screen_table(report) -> str:
    """The safety screen's checks: verdict, value, limit, margin, detail."""
    if report is None:
        return '<p class="note">Not screened ([safety] enabled = false).</p>'
    rows, classes = [], []
    for c in report.checks:
        rows.append(
            [
                c.name,
                c.verdict,
                _num(c.value, c.unit),
                _num(c.limit, c.unit),
                _num(c.margin, c.unit),
                c.detail,
            ]
        )
        classes.append("fail" if c.failed else ("pass" if c.verdict == "pass" else ""))
    out = table(["check", "verdict", "value", "limit", "margin", "detail"], rows, classes)
    if report.reason:
        out += f'<p class="note">Limits of this scenario: {esc(report.reason)}</p>'
    out += "".join(f'<p class="note">Note: {esc(n)}</p>' for n in report.notes)
    return out


def _num(v: float, unit: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.4g} {unit}".strip()
