"""Report sections from the folders of ``estwork tune`` and ``estwork fly``, for :func:`write_report`.

- :func:`tune_section`: what a tune fitted (start, fitted, one-sigma factor and, where a
  reference tuning is given, its value and the ratio), the replay before and after
  (log L, NIS, and position RMSE and NEES where the log has truth) beside a run with the
  reference tuning, and the tune's figures (log L along each parameter, NIS before and after).
- :func:`flight_section`: the contest scores of closed-loop flights beside the seed team's
  (bold where a flight beats it), the estimate's accuracy, and each flight's position
  against its reference.

Both read only what the folders hold (``fit.json`` and ``figures/`` of a tune;
``metrics.json``, ``config.toml`` and ``figures/`` of a flight) and return a
:class:`~estwork.report.build.ReportSection`.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from estwork.config import read_toml
from estwork.errors import DataError
from estwork.report.build import ReportSection, figure_html
from estwork.report.flight_page import SCORES
from estwork.report.panels import RenderedFigure

__all__ = ["flight_label", "flight_section", "tune_section"]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        msg = f"cannot read {str(path)!r}: {err}; run the command that writes it again"
        raise DataError(msg) from err
    if not isinstance(doc, dict):
        msg = f"{str(path)!r} does not hold a JSON object; run the command that writes it again"
        raise DataError(msg)
    return doc


def _num(value: Any, spec: str = ".4g") -> str:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
        return "—"
    return format(float(value), spec)


def _cell_html(cell: str) -> str:
    """A cell's HTML: escaped, ``**text**`` as bold."""
    if len(cell) > 4 and cell.startswith("**") and cell.endswith("**"):
        return f"<b>{html.escape(cell[2:-2])}</b>"
    return html.escape(cell)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> tuple[str, str]:
    """An HTML table and its Markdown twin (first column left-aligned, the others right)."""
    h = "<table><thead><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr></thead><tbody>"
    h += "".join("<tr>" + "".join(f"<td>{_cell_html(c)}</td>" for c in r) + "</tr>" for r in rows)
    md = ["| " + " | ".join(head) + " |", "| --- |" + " ---: |" * (len(head) - 1)]
    md += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return h + "</tbody></table>", "\n".join(md)


def _figure(png: bytes, name: str, caption: str) -> tuple[str, str]:
    """A figure's HTML (embedded, as the report's own) and its Markdown link into ``figures/``."""
    return figure_html(
        RenderedFigure(name, caption, png), name
    ), f"![{caption}](figures/{name})\n\n*{caption}*"


def _dotted(doc: Mapping[str, Any], key: str) -> Any:
    value: Any = doc
    for part in key.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return None
        value = value[part]
    return value


def tune_section(
    tune_dir: Path,
    *,
    reference: Path | None = None,
    reference_run: Mapping[str, Any] | None = None,
    command: str = "",
) -> ReportSection:
    """The section of one ``estwork tune`` folder.

    Args:
        tune_dir: The tune folder (``fit.json``, ``figures/``).
        reference: A tuning TOML to set the fitted values beside (the simulator's noise), or None.
        reference_run: Metrics of the same replay with ``reference`` (``position_rmse_m``,
            ``nees_in_band_fraction``, ``nis_mean``, ``nis_in_band_fraction``, ``loglik``
            where known), shown as a third row of the before/after table.
        command: The tune's command line as the reader would type it (default: the one
            ``fit.json`` records).

    Returns:
        The section (``id=tuning``); its figures are named ``tune_*.png``.

    Raises:
        DataError: ``fit.json`` is missing or unreadable.
    """
    fit = _read_json(tune_dir / "fit.json")
    ref_doc = read_toml(reference) if reference is not None else {}
    ref_name = reference.name if reference is not None else ""
    head = ["parameter", "start", "fitted", "×/÷ (1σ)"] + (
        [f"reference ({ref_name})", "fitted / reference"] if ref_doc else []
    )
    rows: list[list[str]] = []
    for p in fit.get("parameters", []):
        factor = p.get("factor")
        determined = isinstance(factor, int | float) and math.isfinite(factor) and factor < 10
        row = [
            str(p.get("field", p.get("name", "?"))),
            _num(p.get("start")),
            _num(p.get("fitted")),
            _num(factor, ".3g") + ("" if determined else " (not determined by this log)"),
        ]
        if ref_doc:
            ref = _dotted(ref_doc, str(p.get("field", "")))
            ratio = (
                float(p["fitted"]) / float(ref)
                if isinstance(ref, int | float) and ref and isinstance(p.get("fitted"), int | float)
                else None
            )
            row += [_num(ref), _num(ratio, ".2f")]
        rows.append(row)
    params_html, params_md = _table(head, rows)
    keys = (
        ("position_rmse_m", "pos. RMSE online [m]", ".4g"),
        ("nees_in_band_fraction", "NEES p,v in band [-]", ".4g"),
        ("nis_mean", "NIS mean [-]", ".4g"),
        ("nis_in_band_fraction", "NIS in band [-]", ".4g"),
        ("loglik", "log L [nats]", ".1f"),
    )
    logs: Mapping[str, Any] = fit.get("logs", {})
    result_rows: list[list[str]] = []
    for label, runs in logs.items():
        stem = Path(str(label)).stem
        start, fitted = runs.get("start", {}), runs.get("fitted", {})
        result_rows.append(
            [f"{stem}: start (filter defaults, the log's own description)"]
            + [_num(start.get(k), f) for k, _, f in keys]
        )
        result_rows.append([f"{stem}: fitted by tune"] + [_num(fitted.get(k), f) for k, _, f in keys])
    if reference_run is not None:
        result_rows.append(
            [f"reference tuning ({ref_name})"] + [_num(reference_run.get(k), f) for k, _, f in keys]
        )
    runs_html, runs_md = _table(["tuning", *(t for _, t, _ in keys)], result_rows)
    shown = command or str(fit.get("command", ""))
    fitinfo = fit.get("fit", {})
    intro = (
        f"`{fit.get('filter')}`/`{fit.get('oosm')}` noise fitted by maximising the innovation "
        f"log-likelihood of the replay (prediction-error decomposition; truth is never used to fit, "
        f"only to score): −log L {_num(fitinfo.get('neg_loglik_start'), '.6g')} → "
        f"{_num(fitinfo.get('neg_loglik'), '.6g')} in {fitinfo.get('iterations', '?')} iterations, "
        f"{fitinfo.get('evaluations', '?')} replays. ×/÷ (1σ) is the one-sigma factor from the "
        "likelihood's curvature; a factor of 10 or more means the log hardly constrains that value."
    )
    md = ["## Tuning from the data", "", f"Command: `{shown}`", "", intro, "", params_md, "", runs_md, ""]
    parts = [
        "<section id=tuning><h2>Tuning from the data</h2>",
        f"<p>Command: <code>{html.escape(shown)}</code></p>",
        f"<p class=note>{html.escape(intro).replace('`', '')}</p>",
        params_html,
        runs_html,
    ]
    pngs: dict[str, bytes] = {}
    captions = {
        "loglik_profile.png": "log L around the optimum along each fitted parameter (the others held).",
        "nis_0.png": "NIS of every update with the starting and the fitted tuning (expected mean dashed).",
    }
    for name, caption in captions.items():
        path = tune_dir / "figures" / name
        if path.is_file():
            shown_name = f"tune_{name}"
            pngs[shown_name] = path.read_bytes()
            h, m = _figure(pngs[shown_name], shown_name, caption)
            parts.append(h)
            md += [m, ""]
    parts.append("</section>")
    return ReportSection("\n".join(parts), "\n".join(md), pngs)


def flight_label(config: Mapping[str, Any], folder: Path) -> str:
    """What a flight's position loop flew on, from its ``config.toml``: ``ekf/reprocess`` or ``truth``."""
    if config.get("on_truth"):
        return "truth"
    return f"{config.get('filter', '?')}/{config.get('oosm', '?')}" if config.get("filter") else folder.name


def flight_section(flights: Sequence[Path], *, commands: Sequence[str] = ()) -> ReportSection:
    """The section of closed-loop flight folders (``estwork fly``), scores beside the seed team's.

    Args:
        flights: Flight folders (one seed each: ``metrics.json``, ``config.toml``, ``figures/``).
        commands: Their command lines as the reader would type them (default: as recorded).

    Returns:
        The section (``id=flights``); its figures are named ``flight_<folder>_*.png``.

    Raises:
        DataError: A folder's ``metrics.json`` or ``config.toml`` is missing or unreadable.
    """
    head = [
        "scenario",
        "position loop on",
        *(f"{t} [{u}]" for _, t, u in SCORES),
        "pos. RMSE of the estimate [m]",
    ]
    rows: list[list[str]] = []
    seeds_shown: set[str] = set()
    parts_fig: list[str] = []
    md_fig: list[str] = []
    pngs: dict[str, bytes] = {}
    shown_commands: list[str] = []
    for i, folder in enumerate(flights):
        metrics = _read_json(folder / "metrics.json")
        try:
            config = read_toml(folder / "config.toml")
        except (OSError, ValueError) as err:
            msg = f"cannot read {str(folder / 'config.toml')!r}: {err}; fly the flight again"
            raise DataError(msg) from err
        scenario = str(metrics.get("scenario") or config.get("scenario") or "?")
        seed = metrics.get("seed_scores") if isinstance(metrics.get("seed_scores"), dict) else {}
        if seed and scenario not in seeds_shown:
            seeds_shown.add(scenario)
            rows.append([scenario, "(seed team)", *(_num(seed.get(k)) for k, _, _ in SCORES), "—"])
        cells = []
        for key, _, _ in SCORES:
            value, bar = metrics.get(key), seed.get(key) if seed else None
            text = _num(value)
            beats = isinstance(value, int | float) and isinstance(bar, int | float) and value < bar
            cells.append(f"**{text}**" if beats else text)
        est = metrics.get("estimation") if isinstance(metrics.get("estimation"), dict) else {}
        label = flight_label(config, folder)
        rows.append([scenario, label, *cells, _num(est.get("position_rmse_m") if est else None)])
        shown_commands.append(commands[i] if i < len(commands) else str(config.get("command", "")))
        fig = folder / "figures" / "flight_position_reference.png"
        if fig.is_file():
            name = f"flight_{folder.name}_position_reference.png"
            pngs[name] = fig.read_bytes()
            h, m = _figure(
                pngs[name],
                name,
                f"{scenario} flown on {label}: true position per world axis against the reference, "
                "with the online estimate the position loop flew on; wind window shaded.",
            )
            parts_fig.append(h)
            md_fig += [m, ""]
    table_html, table_md = _table(head, rows)
    intro = (
        "The simulated hexacopter flown in closed loop: the position loop on the filter's online "
        "estimate (IMU at 100 Hz, poses at 10 Hz arriving 0.1 s late), scored on the true state from "
        "10 s to the end; bold where a flight beats the seed team's figure."
    )
    cmds_html = "".join(f"<li><code>{html.escape(c)}</code></li>" for c in shown_commands)
    md = [
        "## Closed-loop flights",
        "",
        intro,
        "",
        *(f"- `{c}`" for c in shown_commands),
        "",
        table_md,
        "",
        *md_fig,
    ]
    parts = [
        "<section id=flights><h2>Closed-loop flights</h2>",
        f"<p class=note>{html.escape(intro)}</p>",
        f"<ul>{cmds_html}</ul>",
        table_html,
        *parts_fig,
        "</section>",
    ]
    return ReportSection("\n".join(parts), "\n".join(md), pngs)
