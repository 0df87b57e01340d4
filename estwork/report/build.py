"""``write_report``: a self-contained HTML page and a Markdown page with PNGs, from run folders.

One run gives its appendix: metrics (online and delay-compensated side by side), the
command line, the resolved configuration and every figure of :mod:`estwork.report.panels`.
Several runs add, first, a comparison table sortable by any metric (a few lines of inline
JavaScript, no network), with a column per compare parameter that differs between the runs
(tuning file, grid values), and grouped bar charts (one colour per filter, a group per log
and grid point), then one section per run.  ``index.html`` embeds its figures (base64
PNG); ``index.md`` links ``figures/*.png`` beside it.  The folder is written atomically
with a ``report`` marker.
"""

from __future__ import annotations

import base64
import html
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estwork.eval.metrics import filtered_key
from estwork.outputs import atomic_dir, check_output
from estwork.replay.rundir import RunFolder, read_run
from estwork.report.panels import (
    COMPACT,
    RenderedFigure,
    comparison_bars,
    grid_point_text,
    log_name,
    param_text,
    run_figures,
    run_params,
    varying_params,
)

__all__ = ["COMPARED_METRICS", "PAGE_CSS", "REPORT_KIND", "ReportSection", "figure_html", "write_report"]

REPORT_KIND = "report"
"""Marker kind of a report folder."""

COMPARED_METRICS: tuple[tuple[str, str], ...] = (
    ("position_rmse_m", "pos. RMSE online [m]"),
    ("position_rmse_filtered_m", "pos. RMSE compensated [m]"),
    ("velocity_rmse_mps", "vel. RMSE online [m/s]"),
    ("attitude_rmse_deg", "att. RMSE online [deg]"),
    ("ate_m", "ATE SE(3) online [m]"),
    ("nees_in_band_fraction", "NEES p,v in band [-]"),
    ("nis_in_band_fraction", "NIS in band [-]"),
    ("innovation_acf_in_band_fraction", "ACF in band [-]"),
    ("updates_applied", "updates [-]"),
    ("imu_steps_per_s", "steps/s [1/s]"),
)
"""Columns of the comparison table, with their headings; the first ones are also charted."""

_CHARTED = 7


@dataclass(frozen=True, slots=True)
class ReportSection:
    """A section a caller adds to a report, placed after the comparison and before the runs.

    Attributes:
        html: The section's HTML (a ``<section>`` with its heading; figures embedded).
        markdown: The same as Markdown, its figures linked as ``figures/<name>``.
        pngs: The figures the Markdown links: file name in ``figures/`` → PNG bytes.
    """

    html: str
    markdown: str
    pngs: Mapping[str, bytes] = field(default_factory=dict)


_UNITS = {"_mps2": "m/s²", "_radps": "rad/s", "_mps": "m/s", "_deg": "deg", "_m": "m", "_s": "s"}

_SORT_JS = """
document.querySelectorAll('table.sortable th').forEach(function (th, col) {
  th.addEventListener('click', function () {
    var body = th.closest('table').tBodies[0];
    var rows = Array.from(body.rows);
    var up = th.dataset.dir !== 'up';
    th.closest('tr').querySelectorAll('th').forEach(function (h) { h.dataset.dir = ''; });
    th.dataset.dir = up ? 'up' : 'down';
    rows.sort(function (a, b) {
      var x = a.cells[col].dataset.v, y = b.cells[col].dataset.v;
      var nx = parseFloat(x), ny = parseFloat(y);
      var c = (isNaN(nx) || isNaN(ny)) ? String(x).localeCompare(String(y)) : nx - ny;
      return up ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""

_CSS = """
body { font-family: Georgia, 'DejaVu Serif', serif; max-width: 62rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1, h2, h3 { font-family: 'DejaVu Sans', Arial, sans-serif; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #bbb; padding: 0.25rem 0.5rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
table.sortable th { cursor: pointer; background: #eef; }
table.sortable th[data-dir=up]::after { content: ' ▲'; }
table.sortable th[data-dir=down]::after { content: ' ▼'; }
figure { margin: 1rem 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9rem; color: #444; }
pre { background: #f6f6f6; padding: 0.6rem; overflow-x: auto; font-size: 0.8rem; }
.note { color: #555; font-size: 0.9rem; }
.wide { overflow-x: auto; width: max-content; max-width: calc(100vw - 2rem); position: relative; left: 50%;
        transform: translateX(-50%); }
.wide table { font-size: 0.85rem; }
details { margin: 0.5rem 0; }
"""


def _unit(key: str) -> str:
    if key.endswith("_per_s"):
        return "1/s"
    for suffix, unit in _UNITS.items():
        if key.endswith(suffix):
            return unit
    return "-"


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


HEADLINE: tuple[tuple[str, str], ...] = (
    ("position_rmse_m", "position RMSE (norm)"),
    ("position_rmse_xyz_m", "position RMSE per axis x, y, z"),
    ("velocity_rmse_mps", "velocity RMSE (norm)"),
    ("attitude_rmse_deg", "attitude RMSE (angle)"),
    ("bias_accel_rmse_mps2", "accelerometer bias RMSE"),
    ("bias_gyro_rmse_radps", "gyro bias RMSE"),
    ("ate_m", "ATE after SE(3) alignment (RMSE)"),
    ("rpe_1s_trans_rmse_m", "RPE over 1 s, translation (RMSE)"),
    ("rpe_1s_rot_rmse_deg", "RPE over 1 s, rotation (RMSE)"),
    ("nees_mean", "NEES p,v mean (6 dof: 6 expected)"),
    ("nees_in_band_fraction", "NEES p,v in 95 % band (0.95 expected)"),
    ("nis_mean", "NIS mean (measurement size expected)"),
    ("nis_in_band_fraction", "NIS in 95 % band (0.95 expected)"),
    ("innovation_acf_in_band_fraction", "innovation autocorrelation in white band"),
    ("updates_applied", "updates applied"),
    ("updates_too_late", "updates too late for the history"),
    ("imu_steps", "IMU steps"),
    ("wall_s", "wall time of the replay"),
    ("imu_steps_per_s", "IMU steps per second"),
)
"""Rows of a run's main metrics table (all other keys go to the full table)."""


def _metric_rows(metrics: dict[str, Any], *, headline: bool) -> list[tuple[str, str, str, str]]:
    """(metric, unit, online, compensated); compensated is ``—`` without a twin.

    ``headline`` gives the :data:`HEADLINE` rows with their descriptions, else every key.
    """
    if headline:
        return [
            (f"{text} ({key})", _unit(key), _fmt(metrics[key]), _fmt(metrics.get(filtered_key(key))))
            for key, text in HEADLINE
            if key in metrics
        ]
    twins = {filtered_key(k) for k in metrics}
    rows = []
    for key in sorted(metrics):
        if key in twins or key in ("filter", "oosm") or "_filtered" in key:
            continue
        rows.append((key, _unit(key), _fmt(metrics[key]), _fmt(metrics.get(filtered_key(key)))))
    return rows


def _table_html(rows: list[tuple[str, str, str, str]]) -> str:
    body = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(u)}</td><td>{html.escape(a)}</td>"
        f"<td>{html.escape(b)}</td></tr>"
        for k, u, a, b in rows
    )
    head = "<thead><tr><th>metric</th><th>unit</th><th>online</th><th>compensated</th></tr></thead>"
    return f"<table>{head}<tbody>{body}</tbody></table>"


def _sort_value(value: Any) -> str:
    """What the table sorts a cell by: the number, or empty for none."""
    return repr(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else ""


def _param_cell(value: Any) -> str:
    """A parameter's table cell: sorted by the number, or by the text (a tuning file's name)."""
    text = html.escape(param_text(value))
    shown = _sort_value(value) or ("" if value is None else text)
    return f'<td data-v="{shown}">{text}</td>'


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-").lower()


def _shown_path(path: Path, base: Path) -> str:
    """``path`` relative to the report's parent folder when it lies below it, else as given."""
    try:
        return str(Path(os.path.abspath(path)).relative_to(Path(os.path.abspath(base))))
    except ValueError:
        return str(path)


PAGE_CSS = _CSS
"""The style sheet of every estwork report page (also the flight report's)."""


def _run_section(
    run: RunFolder, prefix: str, anchor: str, *, compact: bool, base: Path, params: Sequence[str] = ()
) -> tuple[list[str], list[str], dict[str, bytes]]:
    """The HTML and Markdown of one run's appendix, and its PNGs by file name.

    ``params`` are the compare parameters that tell this run from the others (its heading names
    their values).
    """
    figures = run_figures(run, only=COMPACT if compact else None)
    level = 3 if compact else 2
    h, hx = "#" * level, f"h{level}"
    point = grid_point_text(run, params)
    title = f"{run.label}{f' ({point})' if point else ''} on {log_name(run)}"
    shown = _shown_path(run.path, base)
    command = str(run.config.get("command", "(not recorded)"))
    config_text = (run.path / "config.toml").read_text(encoding="utf-8")
    rows = _metric_rows(run.metrics, headline=True)
    every = _metric_rows(run.metrics, headline=False)
    comp = (
        "delay-compensated (``estimates_filtered``)"
        if run.filtered is not None
        else "no compensated estimate"
    )
    md = [
        f"{h} {title}",
        "",
        f"Run folder `{shown}`. Online = what a controller had at each IMU step; compensated = "
        f"every measurement applied at its stamp ({comp.replace('``', '`')}).",
        "",
        f"Command: `{command}`",
        "",
        "| metric | unit | online | compensated |",
        "| --- | --- | ---: | ---: |",
        *(f"| {k} | {u} | {a} | {b} |" for k, u, a, b in rows),
        "",
        "<details><summary>Every metric (metrics.json)</summary>",
        "",
        "| metric | unit | online | compensated |",
        "| --- | --- | ---: | ---: |",
        *(f"| {k} | {u} | {a} | {b} |" for k, u, a, b in every),
        "",
        "</details>",
        "",
    ]
    out = [
        f'<section id="{anchor}"><{hx}>{html.escape(title)}</{hx}>',
        f"<p class=note>Run folder <code>{html.escape(shown)}</code>. <b>Online</b> = what a "
        "controller had at each IMU step; <b>compensated</b> = every measurement applied at its stamp "
        f"({html.escape(comp.replace('``', ''))}).</p>",
        f"<p>Command: <code>{html.escape(command)}</code></p>",
        _table_html(rows),
        f"<details><summary>Every metric (metrics.json)</summary>{_table_html(every)}</details>",
        "<details><summary>Resolved configuration (config.toml)</summary>"
        f"<pre>{html.escape(config_text)}</pre></details>",
    ]
    md += [
        "<details><summary>Resolved configuration (config.toml)</summary>",
        "",
        "```toml",
        config_text.rstrip(),
        "```",
        "",
        "</details>",
        "",
    ]
    pngs: dict[str, bytes] = {}
    for fig in figures:
        name = f"{prefix}{fig.name}.png"
        pngs[name] = fig.png
        md += [f"![{fig.caption}](figures/{name})", "", f"*{fig.caption}*", ""]
        out.append(_figure_html(fig, name))
    out.append("</section>")
    return out, md, pngs


def _figure_html(fig: RenderedFigure, name: str) -> str:
    data = base64.b64encode(fig.png).decode("ascii")
    caption = html.escape(fig.caption)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{caption}" data-name="{html.escape(name)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


figure_html = _figure_html
"""``figure_html(fig, name)``: a ``<figure>`` embedding the PNG, with its caption."""


def _comparison(runs: Sequence[RunFolder]) -> tuple[list[str], list[str], dict[str, bytes]]:
    present = [(k, t) for k, t in COMPARED_METRICS if any(k in r.metrics for r in runs)]
    params = varying_params(runs)  # a compare's tuning file and grid values, where they differ
    head = ["run", "log", "filter", "strategy", *params, *(t for _, t in present)]
    md = [
        "## Comparison",
        "",
        f"{len(runs)} runs. Online = estimate a controller had at each IMU step; compensated = with every "
        "measurement applied at its stamp (reprocess only). Bands are two-sided 95 % χ².",
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join(["---"] * 4 + ["---:"] * (len(params) + len(present))) + " |",
    ]
    cells_html = []
    for i, r in enumerate(runs):
        base = [r.label, log_name(r), str(r.metrics.get("filter", "")), str(r.metrics.get("oosm", ""))]
        given = [run_params(r).get(k) for k in params]
        vals = [r.metrics.get(k) for k, _ in present]
        md.append(
            "| " + " | ".join([*base, *(param_text(v) for v in given), *(_fmt(v) for v in vals)]) + " |"
        )
        link = f'<a href="#run-{i:02d}">{html.escape(base[0])}</a>'
        tds = [f'<td data-v="{html.escape(base[0])}">{link}</td>']
        tds += [f'<td data-v="{html.escape(b)}">{html.escape(b)}</td>' for b in base[1:]]
        tds += [_param_cell(v) for v in given]
        tds += [f'<td data-v="{_sort_value(v)}">{_fmt(v)}</td>' for v in vals]
        cells_html.append("<tr>" + "".join(tds) + "</tr>")
    out = [
        "<section id=comparison><h2>Comparison</h2>",
        f"<p class=note>{len(runs)} runs; click a column heading to sort. Online = estimate a "
        "controller had at each IMU step; compensated = every measurement applied at its stamp "
        "(reprocess only). "
        "Bands are two-sided 95 % χ².</p>",
        '<div class=wide><table class="sortable" id="comparison-table"><thead><tr>'
        + "".join(f"<th>{html.escape(h)}</th>" for h in head)
        + "</tr></thead><tbody>"
        + "".join(cells_html)
        + "</tbody></table></div>",
    ]
    md.append("")
    pngs: dict[str, bytes] = {}
    for fig in comparison_bars(runs, present[:_CHARTED]):
        name = f"{fig.name}.png"
        pngs[name] = fig.png
        md += [f"![{fig.caption}](figures/{name})", "", f"*{fig.caption}*", ""]
        out.append(_figure_html(fig, name))
    out.append("</section>")
    return out, md, pngs


def _add_figures(pngs: dict[str, bytes], more: Mapping[str, bytes]) -> None:
    """Add ``more`` to the report's figures; a name already taken (a section's against a run's) is refused."""
    clash = sorted(set(more) & set(pngs))
    if clash:
        msg = f"report section figure names clash with others: {clash}"
        raise ValueError(msg)
    pngs.update(more)


def write_report(
    runs: Sequence[Path],
    out: Path,
    *,
    title: str,
    force: bool = False,
    sections: Sequence[ReportSection] = (),
    intro: str = "",
) -> Path:
    """Write the report of one or several run folders.

    Args:
        runs: Complete run folders (written by :func:`estwork.replay.rundir.write_run`).
        out: Report folder: ``index.html``, ``index.md``, ``figures/*.png``.
        title: Heading of the report (says what is compared).
        force: Replace an existing report folder (only one estwork wrote).
        sections: Sections placed after the comparison, before the runs (``estwork demo``'s
            tuning and flights); their figure names must not clash with the runs'.
        intro: A paragraph of plain text under the title (escaped; empty: none).

    Returns:
        The path of ``index.html``.

    Raises:
        DataError: A run folder is missing a file or is not complete (named in the message).
        OutputError: ``out`` is unusable (see :func:`estwork.outputs.check_output`).
    """
    if not runs:
        msg = "write_report needs at least one run folder"
        raise ValueError(msg)
    check_output(out, inputs=list(runs), force=force, kind=REPORT_KIND)
    loaded = [read_run(Path(p)) for p in runs]
    html_parts = [f"<h1>{html.escape(title)}</h1>"]
    md = [f"# {title}", ""]
    if intro:
        html_parts.append(f"<p>{html.escape(intro)}</p>")
        md += [intro, ""]
    pngs: dict[str, bytes] = {}
    if len(loaded) > 1:
        h, m, p = _comparison(loaded)
        html_parts += h
        md += m
        pngs |= p
    for section in sections:
        html_parts.append(section.html)
        md += [section.markdown.rstrip(), ""]
        _add_figures(pngs, section.pngs)
    if len(loaded) > 1:
        html_parts.append("<h2>Runs</h2>")
        md += ["## Runs", ""]
    params = varying_params(loaded)
    for i, run in enumerate(loaded):
        several = len(loaded) > 1
        prefix = f"run-{i:02d}-{_slug(log_name(run))}-{_slug(run.label)}-" if several else ""
        h, m, p = _run_section(
            run, prefix, f"run-{i:02d}", compact=several, base=Path(out).parent, params=params
        )
        html_parts += h
        md += m
        _add_figures(pngs, p)
    page = (
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        + "\n".join(html_parts)
        + f"<script>{_SORT_JS}</script></body></html>\n"
    )
    # the runs as seen from the report folder, so a folder holding both can move as a whole
    where = [os.path.relpath(os.path.abspath(p), os.path.abspath(out)) for p in runs]
    with atomic_dir(out, REPORT_KIND, marker={"title": title, "runs": where}) as tmp:
        (tmp / "figures").mkdir()
        for name, data in sorted(pngs.items()):
            (tmp / "figures" / name).write_bytes(data)
        (tmp / "index.md").write_text("\n".join(md).rstrip() + "\n", encoding="utf-8")
        (tmp / "index.html").write_text(page, encoding="utf-8")
    return Path(out) / "index.html"
