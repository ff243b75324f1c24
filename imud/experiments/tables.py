"""One table per experiment: the thesis's number beside imud's, as text or as data."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imud.plain import plain

COLUMNS = ("thesis", "imud thesis preset", "imud default preset")


@dataclass
class Row:
    label: str
    cells: tuple[str, ...]
    values: dict = field(default_factory=dict)   # the numbers behind the cells (tests, --json)


@dataclass
class Table:
    key: str                 # short name: imud experiments --only KEY
    title: str               # what the thesis calls it (section, figure, table)
    setup: str               # sensors, rates, seeds, trajectories
    columns: tuple[str, ...] = COLUMNS
    rows: list[Row] = field(default_factory=list)
    figures: dict = field(default_factory=dict)   # name -> data for imud.plots.experiments

    def add(self, label: str, *cells: str, **values) -> Row:
        row = Row(label, tuple(cells), values)
        self.rows.append(row)
        return row

    def row(self, label: str) -> Row:
        for r in self.rows:
            if r.label == label:
                return r
        raise KeyError(f"{self.key}: no row {label!r}")

    def render(self) -> str:
        head = ("quantity",) + tuple(self.columns)
        body = [(r.label,) + tuple(r.cells) + ("",) * (len(self.columns) - len(r.cells))
                for r in self.rows]
        widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
        line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
        out = [f"== {self.title}", f"   {self.setup}", line(head), line(tuple("-" * w for w in widths))]
        out += [line(b) for b in body]
        return "\n".join(out)

    def to_dict(self) -> dict:
        return {"key": self.key, "title": self.title, "setup": self.setup, "columns": list(self.columns),
                "rows": [{"label": r.label, "cells": list(r.cells), "values": plain(r.values)}
                         for r in self.rows]}


def stat(values, digits: int = 3, unit: str = "") -> str:
    """mean ± sd over the seeds (just the value for one), NaN-safe."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return "n/a"
    u = f" {unit}" if unit else ""
    if len(v) == 1:
        return f"{v[0]:.{digits}f}{u}"
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f}{u}"
