"""Results as tables and plots: flattened records, CSV, a plot of one field against another."""

from __future__ import annotations

import csv
import difflib
import io
import json
import math
import numbers
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from derod.errors import DerodError
from derod.output.files import atomic_write_text
from derod.solvers.result import CONVERGED
from derod.sweep.store import latest_records

# --------------------------------------------------------------------------------------------
# exporting and plotting


def lookup(record: Mapping, name: str) -> object:
    """The value of ``name`` in a record: a parameter (``rod.length``, ``eps``) or a dotted
    field (``errors.curvature``, ``stability.critical``, ``stability.eigenvalues.0``)."""
    params = record.get("params") or {}
    if name in params:
        return params[name]
    value: object = record
    for part in name.split("."):
        if isinstance(value, Mapping) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return None
    return value


def flatten_record(record: Mapping) -> dict:
    """One CSV row: case_id, index, status, message, the params (their own names), then every
    other field flattened with dotted names (``errors.curvature``); lists as JSON; the
    resolved ``scene`` is left out (it stays in the JSON Lines file)."""
    row: dict[str, object] = {k: record.get(k) for k in ("case_id", "index", "status",
                                                         "message")}
    params = record.get("params") or {}
    if not isinstance(params, Mapping):
        raise DerodError(f"record {record.get('index')} ({record.get('case_id')}): 'params' "
                         f"must be a table, got {type(params).__name__}")
    for k, v in params.items():
        row[k] = v

    def walk(prefix: str, value: object) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, list):
            row[prefix] = json.dumps(value)
        else:
            row[prefix] = value

    for k, v in record.items():
        if k in ("case_id", "index", "status", "message", "params", "scene"):
            continue
        walk(k, v)
    return row


def write_csv(records: Iterable[Mapping], path: str | os.PathLike[str]) -> Path:
    """Write flattened records (:func:`flatten_record`) as CSV, atomically."""
    rows = [flatten_record(r) for r in records]
    columns: list[str] = []
    for r in rows:
        columns.extend(k for k in r if k not in columns)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, buf.getvalue())


def _number(value: object) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, numbers.Real) and math.isfinite(float(value)):
        return float(value)
    return None


def plot_results(records: Iterable[Mapping], x: str, y: str, out: str | os.PathLike[str],
                 hue: str | None = None, title: str | None = None) -> Path:
    """A PNG of field ``y`` against ``x`` (one line per value of ``hue``); cases that did not
    converge are drawn as crosses. Written atomically (matplotlib Figure + Agg canvas)."""
    from matplotlib.figure import Figure

    from derod.output.figures import save_figure

    recs = list(latest_records(records).values())
    if not recs:
        raise DerodError("no records to plot")
    groups: dict[object, list[tuple[float, float, bool]]] = {}
    for r in recs:
        xv, yv = _number(lookup(r, x)), _number(lookup(r, y))
        if xv is None or yv is None:
            continue
        hv = lookup(r, hue) if hue else None
        key = json.dumps(hv) if isinstance(hv, list | dict) else hv
        groups.setdefault(key, []).append((xv, yv, r.get("status") == CONVERGED))
    if not groups:
        known = sorted(flatten_record(recs[0]))
        close = difflib.get_close_matches(y, known, n=1) or difflib.get_close_matches(
            x, known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise DerodError(f"no record has numbers for both --x {x} and --y {y}{hint}; fields: "
                         + ", ".join(k for k in known if k not in ("case_id", "message"))[:400])
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)

    def sort_key(k: object) -> tuple:
        return (0, k, "") if _number(k) is not None else (1, 0.0, str(k))

    for i, key in enumerate(sorted(groups, key=sort_key)):
        pts = sorted(groups[key])
        xs = np.array([p[0] for p in pts])
        ys = np.array([p[1] for p in pts])
        ok = np.array([p[2] for p in pts])
        color = f"C{i % 10}"
        label = None
        if hue:
            label = f"{hue} = {key:.6g}" if isinstance(key, float) else f"{hue} = {key}"
        ax.plot(xs, ys, "-", color=color, lw=1.2, label=label)
        ax.plot(xs[ok], ys[ok], "o", color=color, ms=5)
        if (~ok).any():
            ax.plot(xs[~ok], ys[~ok], "x", color=color, ms=7, mew=1.5,
                    label="not converged" if i == 0 else None)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(title or f"{y} against {x}", fontsize=10)
    ax.grid(alpha=0.3)
    if hue or any(not p[2] for g in groups.values() for p in g):
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out)

