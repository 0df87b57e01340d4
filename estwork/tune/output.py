"""What ``estwork tune`` writes: ``tuning.toml``, ``fit.json``, ``evaluations.csv`` and a report page.

``tuning.toml`` is a complete tuning file for ``--config`` (every noise value, the
fitted ones replaced); extrinsics that came from a log's own description are left
out, so that each log keeps its own.  ``fit.json`` holds the fitted values, their
one-sigma factors, the curvature, the optimiser's account and, per log, the
before/after figures (NIS; where truth is present position RMSE and NEES, which
are reported and never used to fit).  The report page is ``index.html`` with
the PNGs in ``figures/``.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from estwork.config import dump_toml, to_mapping
from estwork.filters.tuning import Tuning
from estwork.tune.fit import TuneResult
from estwork.tune.params import PARAMETERS

__all__ = ["short_labels", "tuning_document", "write_figures", "write_index"]


def short_labels(paths: Sequence[str]) -> dict[str, str]:
    """Each log path by its last components, as few as tell the logs apart (``fit.json`` keeps them whole).

    ``/data/a/MH_01/mav0`` and ``/data/b/MH_02/mav0`` → ``MH_01/mav0``, ``MH_02/mav0``; one log
    → its file or folder name.
    """
    parts = {p: Path(p).parts for p in paths}
    longest = max((len(q) for q in parts.values()), default=0)
    for depth in range(1, longest):
        labels = {p: "/".join(q[-depth:]) for p, q in parts.items()}
        if len(set(labels.values())) == len(labels):
            return labels
    return {p: p for p in paths}


def tuning_document(tuning: Tuning, provenance: Mapping[str, str]) -> dict[str, Any]:
    """The fitted tuning as TOML-ready tables, without the extrinsics a log supplied.

    Args:
        tuning: The fitted tuning (of the first log).
        provenance: Dotted key → source of the starting tuning.

    Returns:
        Nested tables for :func:`~estwork.config.dump_toml`.
    """
    doc = to_mapping(tuning)
    for key in ("lever_arm_m", "sensor_rotation_xyzw"):
        if provenance.get(key, "").startswith("data:") or not doc.get(key):
            doc.pop(key, None)
    for table in ("initial",):
        sub = doc.get(table, {})
        for k in [k for k, v in sub.items() if v == []]:
            del sub[k]
    return doc


def factor_text(factor: float) -> str:
    """A value's one-sigma multiplicative factor as written after it: ``x/÷ 1.23``, or why there is none."""
    if not math.isfinite(factor):
        return "x/÷ n/a: no maximum's curvature there (a search bound, or a fit that stopped early)"
    return f"x/÷ {factor:.3g}"


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float as None (``null``): strict JSON has no NaN or Infinity."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def tuning_text(tuning: Tuning, provenance: Mapping[str, str], result: TuneResult, header: str) -> str:
    """``tuning.toml``: a comment header (command, fitted values ×/÷ factor) and the tables."""
    lines = [f"# {line}" for line in header.splitlines()]
    lines.append("# fitted by the innovation log-likelihood (one-sigma multiplicative factor):")
    for name, value, factor in zip(result.names, result.values, result.factor, strict=True):
        lines.append(f"#   {PARAMETERS[name]} = {value:.6g}  ({factor_text(factor)})")
    return "\n".join(lines) + "\n" + dump_toml(tuning_document(tuning, provenance))


_STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
    "td,th{padding:2px 8px;border-bottom:1px solid #ccc}"
    "img{max-width:100%;height:auto}"
)


def _png(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode("ascii")


def write_figures(out: Path, result: TuneResult, nis: Mapping[str, tuple[Any, Any]]) -> list[Path]:
    """The profile of log L along each parameter, and the NIS before and after, as PNGs.

    Args:
        out: Folder for ``figures/``.
        result: The fit (its profiles).
        nis: Log label → (innovations before, innovations after) frames (``nis``, ``dim``, ``accepted``).

    Returns:
        The PNG paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    from matplotlib.ticker import NullFormatter

    shown = short_labels(list(nis))

    n = len(result.names)
    cols = min(n, 3)  # three profiles a row: the page stays within its width
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, name, theta in zip(axes.flat, result.names, result.theta, strict=False):
        offsets, neg = result.profile.get(name, (np.zeros(1), np.array([result.neg_loglik])))
        factors = np.exp(offsets)  # the value over the fitted one
        ax.plot(factors, -(neg - result.neg_loglik), "o-", ms=3)
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ticks = [math.exp(o) for o in (-1.0, -0.5, 0.0, 0.5, 1.0)]
        ax.set_xticks(ticks, [f"×{f:.2g}" for f in ticks])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(f"{name}: fitted {math.exp(theta):.3g}", fontsize=8)
        ax.set_xlabel(f"{PARAMETERS[name].split('.')[1]} / fitted", fontsize=7)
        ax.set_ylabel("log L − log L(opt) [nats]", fontsize=7)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    paths.append(figs / "loglik_profile.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    for i, (label, (before, after)) in enumerate(nis.items()):
        fig, ax = plt.subplots(figsize=(6.0, 3.0))
        for frame, what in ((before, "start"), (after, "fitted")):
            ok = frame["accepted"].to_numpy(dtype=bool)
            t_s = (frame.index.to_numpy()[ok] - frame.index.to_numpy()[0]) * 1e-9
            ax.plot(
                t_s, frame["nis"].to_numpy()[ok], lw=0.6, label=f"{what} (mean {frame['nis'][ok].mean():.3g})"
            )
        dim = float(np.median(before["dim"])) if len(before) else 3.0
        ax.axhline(dim, color="k", lw=0.8, ls="--", label=f"expected mean {dim:g}")
        ax.set_yscale("log")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("NIS")
        ax.set_title(f"NIS on {shown[label]}: the starting tuning and the fitted one", fontsize=8)
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(figs / f"nis_{i}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def _table(rows: Sequence[Sequence[str]]) -> str:
    head, *body = rows
    out = ["<table><tr>" + "".join(f"<th>{c}</th>" for c in head) + "</tr>"]
    out.extend("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in body)
    return "\n".join(out) + "</table>"


def write_index(out: Path, summary: Mapping[str, Any], figures: Sequence[Path]) -> Path:
    """``index.html`` (figures embedded) from the ``fit.json`` summary."""
    params = [["parameter", "start", "fitted", "×/÷ (1σ)", "note"]]
    for p in summary["parameters"]:
        side = p.get("at_bound", "")
        note = f"on the {side} bound of the search (×/÷ 1000 the start): no optimum" if side else ""
        params.append([p["field"], f"{p['start']:.4g}", f"{p['fitted']:.4g}", f"{p['factor']:.3g}", note])
    logs = [["log", "what", "start", "fitted"]]
    shown = short_labels(list(summary["logs"]))
    for label, runs in summary["logs"].items():
        cell = f'<span title="{html.escape(label)}">{html.escape(shown[label])}</span>'
        for key in ("loglik", "nis_mean", "position_rmse_m", "nees_in_band_fraction"):
            if key in runs["start"]:
                logs.append([cell, key, f"{runs['start'][key]:.5g}", f"{runs['fitted'][key]:.5g}"])
    imgs = "\n".join(f'<p><img src="data:image/png;base64,{_png(p)}" alt="{p.name}"></p>' for p in figures)
    fit = summary["fit"]
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>estwork tune</title>
<style>{_STYLE}</style>
</head><body><h1>estwork tune: {summary["filter"]}/{summary["oosm"]}</h1>
<p>Maximum innovation likelihood over {len(summary["logs"])} log(s); −log L {fit["neg_loglik_start"]:.6g} →
{fit["neg_loglik"]:.6g} in {fit["iterations"]} iterations, {fit["evaluations"]} evaluations
({"converged" if fit["converged"] else "not converged: " + fit["message"]}). Truth, where present, is
reported only.</p>
{_table(params)}
<h2>Before and after</h2>
{_table(logs)}
<h2>Figures</h2>
{imgs}
</body></html>
"""
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    text = json.dumps(_json_safe(summary), indent=1, sort_keys=True, allow_nan=False)
    (out / "fit.json").write_text(text + "\n", encoding="utf-8")
    return path
