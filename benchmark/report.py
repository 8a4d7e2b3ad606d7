"""HTML reports from stored results: ``<results>/<suite>/report.html`` and ``<results>/index.html``.

A report is one self-contained page (no external file, no network): the suite's tables
(``summary.md`` and ``published.md`` as HTML tables) and the figures of
:mod:`benchmark.plots`, embedded as PNG data URIs, drawn from ``runs.h5`` only (nothing is
simulated). A figure the stored runs cannot give (no Q filter, no harmonic set) is listed
with its reason instead. The index links every suite's report and holds the comparison
tables (the Markdown files at the top of the results folder).
"""
from __future__ import annotations

import base64
import html
import io
import json
import re
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .errors import BenchmarkError
from .results import atomic_write_text
from .store import STORE_NAME, RunRecord, StoreError, TraceStore

__all__ = ["markdown_to_html", "suite_report", "write_index", "write_reports", "report_suites", "FigureItem"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;max-width:1200px;
     color:#1b1b1b;padding:0 16px}
h1{font-size:1.6em} h2{font-size:1.25em;border-bottom:1px solid #ddd;padding-bottom:4px;margin-top:1.6em}
table{border-collapse:collapse;margin:8px 0 16px;font-size:0.82em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right} th{background:#f1f3f6}
td:first-child,th:first-child{text-align:left}
figure{margin:12px 0 24px} figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:0.85em;color:#444} .meta{color:#444;font-size:0.9em} code{background:#f4f4f4;padding:0 3px}
.skipped{color:#777;font-size:0.85em}
"""
# Counts what the browser actually rendered (read back by the headless-browser test).
_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.querySelectorAll('figure img'));
  var shown = imgs.filter(function (i) { var r = i.getBoundingClientRect();
    return i.complete && i.naturalWidth > 0 && r.width > 50 && r.height > 50; });
  var tables = Array.prototype.slice.call(document.querySelectorAll('table')).filter(function (t) {
    var r = t.getBoundingClientRect(); return r.width > 50 && r.height > 10; });
  document.body.setAttribute('data-figures-visible', String(shown.length));
  document.body.setAttribute('data-tables-visible', String(tables.length));
});
"""


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)


def markdown_to_html(text: str) -> str:
    """The Markdown the harness writes (headings, pipe tables, paragraphs) as HTML.

    Parameters
    ----------
    text : str
        Markdown as written by :func:`benchmark.results.markdown_summary`.

    Returns
    -------
    str
        HTML fragment; the first-level heading becomes ``<h2>``, lower levels one level down.
    """
    out, para, lines = [], [], text.splitlines()
    i = 0

    def flush():
        if para:
            out.append(f"<p>{_inline(' '.join(para))}</p>")
            para.clear()

    while i < len(lines):
        line = lines[i].rstrip()
        if line.startswith("|"):
            flush()
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, body = rows[0], [r for r in rows[1:] if not all(re.fullmatch(r":?-{3,}:?", c) for c in r)]
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr></thead><tbody>"
                       + "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
                       + "</tbody></table>")
            continue
        m = re.match(r"(#{1,5})\s+(.*)", line)
        if m:
            flush()
            level = min(len(m.group(1)) + 1, 6)
            out.append(f"<h{level}>{_inline(m.group(2))}</h{level}>")
        elif not line.strip():
            flush()
        elif re.match(r"[-*] ", line):
            flush()
            items = []
            while i < len(lines) and re.match(r"[-*] ", lines[i]):
                items.append(f"<li>{_inline(lines[i][2:].strip())}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
            continue
        else:
            para.append(line.strip())
        i += 1
    flush()
    return "\n".join(out)


@dataclass
class FigureItem:
    """One figure of a report: its id, caption and PNG bytes (or the reason it is missing)."""

    key: str
    caption: str
    png: bytes | None = None
    reason: str = ""


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _figure(key: str, caption: str, draw) -> FigureItem:
    from .plots import PlotUnavailable

    try:
        return FigureItem(key, caption, _png(draw()))
    except PlotUnavailable as exc:
        return FigureItem(key, caption, None, str(exc))


def _pick_label(frame: pd.DataFrame) -> str:
    """The algorithm the figures show: the benchmark entry when it ran, else the first non-baseline one."""
    labels = list(dict.fromkeys(frame["algorithm_label"]))
    for preferred in ("anbdo-multiq", "anbdo-directq"):
        if preferred in labels:
            return preferred
    return next((lbl for lbl in labels if not lbl.startswith("baseline")), labels[0])


def suite_figures(store: TraceStore, frame: pd.DataFrame) -> list[FigureItem]:
    """The figures of one suite's report, drawn from its store (see the module docstring)."""
    from . import plots

    ids = {(r["algorithm_label"], r["test_id"]): r["run_id"] for r in store.rows()}
    label = _pick_label(frame)
    ok = frame[(frame["algorithm_label"] == label) & (frame["error"].fillna("") == "")]
    cache: dict[str, RunRecord] = {}

    def rec(test_id: str) -> RunRecord | None:
        rid = ids.get((label, test_id))
        if rid is None:
            return None
        if rid not in cache:
            cache[rid] = store.read(rid)
        return cache[rid]

    def first(kind: str | None) -> RunRecord | None:
        rows = ok if kind is None else ok[ok["test_kind"] == kind]
        for test_id in rows["test_id"]:
            r = rec(test_id)
            if r is not None:
                return r
        return None

    items: list[FigureItem] = []
    kinds = list(dict.fromkeys(ok["test_kind"]))
    summary = [r for r in (first(k) for k in kinds) if r is not None]
    items.append(_figure("residual", f"Residual, open vs closed loop, one test of each kind ({label}); as Figs. 5, 8, "
                         "10, 12 of Chen & Tomizuka (2013).", lambda: plots.fig_residual_summary(summary)))
    step = first("simple_step") or first(None)
    change = first("step_change") or step
    missing = lambda what: (lambda: (_ for _ in ()).throw(plots.PlotUnavailable(f"no stored {what} run of {label}")))  # noqa: E731
    items.append(_figure("spectrum", "Error spectra open vs closed loop over the DA/MA window, DA and MA marked; "
                         "as Figs. 6, 9, 11 (2013).", (lambda: plots.fig_spectrum(step)) if step else missing("test")))
    items.append(_figure("sensitivity", "Sensitivity with and without the adapted compensator (nominal model); as "
                         "Fig. 7 (2013).", (lambda: plots.fig_sensitivity(step)) if step else missing("test")))
    items.append(_figure("frequencies", "Identified frequencies over time against the disturbance's; as Fig. 13 "
                         "(2013).", (lambda: plots.fig_frequencies(change)) if change else missing("step-change")))
    items.append(_figure("qfilter", "Q filter and 1 - z^-m Q at the adapted parameters; as Figs. 2-6 of Chen & "
                         "Tomizuka (2015).", (lambda: plots.fig_qfilter(step)) if step else missing("test")))
    def has_harmonics(r: RunRecord | None) -> bool:
        return r is not None and any(isinstance(c, dict) and "fundamental_hz" in c
                                     for c in (r.spec.get("test_definition") or {}).get("components") or [])

    harmonic = None
    for lbl in ("afc-unknown-plant", label):   # the HDD seed's algorithm when it ran
        rows = frame[(frame["algorithm_label"] == lbl) & (frame["error"].fillna("") == "")]
        harmonic = next((r for r in (store.read(ids[(lbl, t)]) for t in rows["test_id"] if (lbl, t) in ids)
                         if has_harmonics(r)), None)
        if harmonic is not None:
            break
    if harmonic is not None:
        who = harmonic.attrs.get("algorithm_label", "")
        items.append(_figure("harmonics", f"Error spectrum at the harmonics before and after ({who}); as Fig. 5 of "
                             "Shahsavari et al.", lambda: plots.fig_harmonics(harmonic)))
        items.append(_figure("feedforward", f"Learned feedforward over one period ({who}); as Fig. 6 of "
                             "Shahsavari et al.",
                             lambda: plots.fig_feedforward(harmonic)))
    general = frame[~frame["test_kind"].isin(["simple_step", "step_change", "chirp"])]
    for test_id in list(dict.fromkeys(general["test_id"]))[:4]:
        runs = [store.read(ids[(lbl, test_id)]) for lbl in dict.fromkeys(frame["algorithm_label"])
                if (lbl, test_id) in ids]
        items.append(_figure(f"sigma3-{test_id}", f"3σ of the residual before and after, test {test_id} (every "
                             "algorithm).", lambda runs=runs: plots.fig_sigma3(runs)))
    return items


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style><script>{_SCRIPT}</script></head>\n<body>\n{body}\n</body></html>\n")


def suite_report(folder: str | Path) -> Path:
    """Write ``<folder>/report.html`` from the folder's tables and trace store; return its path.

    Raises
    ------
    StoreError
        The folder has no readable ``summary.csv``.
    """
    folder = Path(folder)
    try:
        frame = pd.read_csv(folder / "summary.csv", dtype={"error": str})
    except (OSError, ValueError, pd.errors.EmptyDataError) as exc:
        raise StoreError(f"{folder / 'summary.csv'}: no readable summary table ({type(exc).__name__}; run the "
                         "suite first)") from None
    frame["error"] = frame["error"].fillna("") if "error" in frame else ""
    spec = {}
    try:
        spec = json.loads((folder / "spec.json").read_text())
    except (OSError, ValueError):
        pass
    store = TraceStore(folder)
    name = folder.name
    parts = [f"<h1>{html.escape(name)}: {html.escape(str(spec.get('suite_definition', {}).get('suite', {}).get('description', '')))}</h1>"]
    plant = spec.get("plant", {})
    commit = ""
    if (folder / STORE_NAME).exists():
        try:
            ids = store.run_ids()
            if ids:
                commit = str(store.read(ids[0], traces=False).attrs.get("git_commit", ""))
        except StoreError:
            pass
    parts.append(f"<p class=\"meta\">plant <code>{html.escape(str(plant.get('plant', '')))}</code> (model: "
                 f"{html.escape(str(plant.get('plant_model', '')))}; noise: {html.escape(str(plant.get('noise_source', '')))}), "
                 f"seed {html.escape(str(spec.get('seed', '')))}, arb-bench {html.escape(str(spec.get('arb_bench_version', '')))}"
                 f"{', commit ' + html.escape(commit) if commit else ''}; {len(frame)} rows; traces in "
                 f"<code>{STORE_NAME}</code>; generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.</p>")
    parts.append("<h2>Tables</h2>")
    md = folder / "summary.md"
    if md.is_file():
        parts.append(markdown_to_html(md.read_text()).replace("<h2>", "<h3>", 1).replace("</h2>", "</h3>", 1))
    parts.append("<h2>Figures</h2>")
    try:
        items = suite_figures(store, frame) if len(frame) else []
    except StoreError as exc:
        items = []
        parts.append(f"<p class=\"skipped\">no figures: {html.escape(str(exc))}</p>")
    for k, item in enumerate(items, start=1):
        if item.png is None:
            parts.append(f"<p class=\"skipped\" id=\"fig-{html.escape(item.key)}\">{html.escape(item.caption)} "
                         f"Not drawn: {html.escape(item.reason)}</p>")
            continue
        data = base64.b64encode(item.png).decode()
        parts.append(f"<figure id=\"fig-{html.escape(item.key)}\" data-figure=\"{html.escape(item.key)}\">"
                     f"<img alt=\"{html.escape(item.key)}\" src=\"data:image/png;base64,{data}\">"
                     f"<figcaption>Figure {k}. {html.escape(item.caption)}</figcaption></figure>")
    pub = folder / "published.md"
    if pub.is_file():
        parts.append("<h2>Published against measured</h2>")
        parts.append(markdown_to_html(pub.read_text()))
    parts.append("<p class=\"meta\"><a href=\"../index.html\">all suites</a> · <a href=\"summary.csv\">summary.csv</a>"
                 f" · <a href=\"{STORE_NAME}\">{STORE_NAME}</a></p>")
    out = folder / "report.html"
    atomic_write_text(out, _page(f"{name} report", "\n".join(parts)))
    return out


def report_suites(results: str | Path) -> list[Path]:
    """Suite folders under ``results`` that have results (a ``summary.csv``), sorted by name."""
    root = Path(results)
    return sorted(p.parent for p in root.glob("*/summary.csv")) if root.is_dir() else []


def write_index(results: str | Path) -> Path:
    """Write ``<results>/index.html``: the suites with links to their reports, and the comparison tables."""
    root = Path(results)
    rows = []
    for folder in report_suites(root):
        try:
            frame = pd.read_csv(folder / "summary.csv", dtype={"error": str})
        except (OSError, ValueError, pd.errors.EmptyDataError):
            continue
        failed = int((frame.get("error", pd.Series(dtype=str)).fillna("") != "").sum())
        plant = frame["plant"].iloc[0] if "plant" in frame and len(frame) else ""
        model = frame["plant_model"].iloc[0] if "plant_model" in frame and len(frame) else ""
        link = (f"<a href=\"{html.escape(folder.name)}/report.html\">{html.escape(folder.name)}</a>"
                if (folder / "report.html").is_file() else html.escape(folder.name))
        rows.append(f"<tr><td>{link}</td><td>{html.escape(str(plant))}</td><td>{html.escape(str(model))}</td>"
                    f"<td>{frame['algorithm_label'].nunique() if 'algorithm_label' in frame else 0}</td>"
                    f"<td>{frame['test_id'].nunique() if 'test_id' in frame else 0}</td><td>{len(frame)}</td>"
                    f"<td>{failed}</td></tr>")
    parts = ["<h1>arb-bench results</h1>", "<h2>Suites</h2>",
             "<table><thead><tr><th>suite</th><th>plant</th><th>model</th><th>algorithms</th><th>tests</th>"
             "<th>rows</th><th>failed</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"]
    comparisons = sorted(p for p in root.glob("*.md")) + sorted(root.glob("*/compare*.md"))
    comparisons += sorted(p for p in root.glob("compare*/*.md"))
    if comparisons:
        parts.append("<h2>Comparison tables</h2>")
        for path in dict.fromkeys(comparisons):
            parts.append(f"<section data-source=\"{html.escape(str(path.relative_to(root)))}\">"
                         f"<p class=\"meta\">from <code>{html.escape(str(path.relative_to(root)))}</code></p>"
                         f"{markdown_to_html(path.read_text())}</section>")
    out = root / "index.html"
    atomic_write_text(out, _page("arb-bench results", "\n".join(parts)))
    return out


def write_reports(results: str | Path, suites: list[str] | None = None) -> list[Path]:
    """Reports of ``suites`` (default every suite with results) and the index; returns the paths written.

    Raises
    ------
    BenchmarkError
        A named suite has no results, or there is no result at all.
    """
    root = Path(results)
    folders = report_suites(root)
    if suites:
        known = {f.name: f for f in folders}
        for s in suites:
            if s not in known:
                raise StoreError(f"{root / s / 'summary.csv'}: no results of suite '{s}' (run it first; suites "
                                 f"with results: {', '.join(known) or 'none'})")
        folders = [known[s] for s in suites]
    if not folders:
        raise BenchmarkError(f"{root}: no suite results to report (run a suite first)")
    written = [suite_report(f) for f in folders]
    written.append(write_index(root))
    return written
