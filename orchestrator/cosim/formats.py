"""A co-simulation result in other tools' formats: MATLAB ``.mat`` and a self-contained interactive HTML page.

* :func:`write_mat` -- ``scipy.io.savemat`` (MATLAB 5 format, readable by MATLAB, Octave and
  ``scipy.io.loadmat``): ``time`` (n x 1), one n x 1 variable per recorded signal named by
  :func:`matlab_name` (``plant.x`` -> ``plant_x``, ``controller.theta_hat[3]`` -> ``controller_theta_hat_3``),
  ``signal_names`` (a struct: MATLAB name -> ``instance.variable``) and whatever ``extra`` variables the
  caller adds (structs from dicts and dataclasses, see :func:`matlab_value`).
* :func:`write_table_mat` -- a table (a sweep's rows) the same way: one n x 1 variable per column.
* :func:`write_html` -- one plotly figure per file, one subplot per instance, one trace per signal (and per
  run, when several runs are drawn together), written with plotly.js embedded: it opens offline. plotly is
  an optional dependency (``pip install 'auv-cosim[html]'``); :func:`require` says so before a run.

The values are written exactly (float64: ``.mat`` as binary doubles, the HTML's traces as base64 float64
arrays), so both read back equal to ``results.csv``.
"""
from __future__ import annotations

import dataclasses
import enum
import importlib.util
import math
import re
from pathlib import Path
from typing import Mapping

import numpy as np

from .errors import ConfigurationError

#: optional packages: module -> the command that installs it
EXTRAS = {
    "plotly": "pip install 'auv-cosim[html]'",
    "mcap_ros2": "pip install 'auv-cosim[ros2]'",
}
_MATLAB_NAME_MAX = 63          # MATLAB's namelengthmax


def require(module: str, option: str) -> None:
    """ConfigurationError (bad input: nothing has run) when the optional ``module`` is not installed."""
    if importlib.util.find_spec(module) is None:
        raise ConfigurationError(f"{option} needs the Python package {module!r}, which is not installed: "
                                 f"{EXTRAS.get(module, 'pip install ' + module)}", "output")


def matlab_name(signal: str) -> str:
    """A valid MATLAB variable name for ``signal`` ('instance.variable'): every character outside
    [A-Za-z0-9_] becomes '_', runs of '_' collapse, no trailing '_', a leading digit gets 'v'."""
    name = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", signal)).strip("_")
    if not name or not name[0].isalpha():
        name = "v" + name
    return name[:_MATLAB_NAME_MAX]


def matlab_value(obj):
    """``obj`` as something savemat writes: a dataclass or mapping becomes a struct (dict) of its
    (represented) fields, an enum its value, None an empty array, a sequence of numbers an array."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: matlab_value(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.repr}
    if isinstance(obj, Mapping):
        return {matlab_name(str(k)): matlab_value(v) for k, v in obj.items()}
    if isinstance(obj, enum.Enum):
        return matlab_value(obj.value)
    if obj is None:
        return np.zeros((0, 0))
    if isinstance(obj, (str, bool, int, float, np.ndarray, np.generic)):
        return obj
    if isinstance(obj, (list, tuple)):
        items = [matlab_value(v) for v in obj]
        if all(isinstance(v, (int, float, np.ndarray, np.generic)) and not isinstance(v, bool) for v in items):
            try:
                return np.array(items, dtype=float)
            except ValueError:       # ragged
                pass
        cell = np.empty((len(items),), dtype=object)
        cell[:] = items
        return cell
    return str(obj)


def mat_variables(result, extra: Mapping | None = None) -> dict:
    """The variables :func:`write_mat` writes for ``result`` (a CosimResult) and ``extra``."""
    out = {"time": np.asarray(result.time, dtype=float).reshape(-1, 1)}
    names = {}
    for i, signal in enumerate(result.names):
        name = matlab_name(signal)
        if name in out or name in names:
            raise ValueError(f"signals {names.get(name)!r} and {signal!r} have the same MATLAB name {name!r}")
        out[name] = np.ascontiguousarray(result.values[:, i], dtype=float).reshape(-1, 1)
        names[name] = signal
    out["signal_names"] = names
    for key, value in (extra or {}).items():
        if key in out:
            raise ValueError(f"extra MATLAB variable {key!r} collides with a signal")
        out[key] = matlab_value(value)
    return out


def write_mat(result, path, extra: Mapping | None = None) -> Path:
    """Write ``result`` (and ``extra`` variables) to the MATLAB file ``path``; see the module docstring."""
    from scipy.io import savemat

    path = Path(path)
    savemat(path, mat_variables(result, extra), long_field_names=True, do_compression=True, oned_as="column")
    return path


def table_variables(columns, rows) -> dict:
    """One MATLAB variable per table column: n x 1 doubles when every cell is a number or empty (an empty
    cell, e.g. the index of a failed run, is NaN), else a cell array of strings; and ``column_names`` (a
    struct: MATLAB name -> column name)."""
    out, names = {}, {}
    number = lambda v: isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)  # noqa: E731
    for c in columns:
        cells = [r.get(c) for r in rows]
        name = matlab_name(c)
        if name in out:
            raise ValueError(f"columns {names[name]!r} and {c!r} have the same MATLAB name {name!r}")
        if any(number(v) for v in cells) and all(number(v) or v in (None, "") for v in cells):
            out[name] = np.array([float(v) if number(v) else math.nan for v in cells]).reshape(-1, 1)
        else:
            out[name] = matlab_value(["" if v is None else str(v).lower() if isinstance(v, bool) else str(v)
                                      for v in cells])
        names[name] = c
    out["column_names"] = names
    return out


def write_table_mat(columns, rows, path, extra: Mapping | None = None) -> Path:
    """Write a table (``rows``: dicts keyed by ``columns``) to the MATLAB file ``path``, one variable per column."""
    from scipy.io import savemat

    variables = table_variables(columns, rows)
    variables.update({k: matlab_value(v) for k, v in (extra or {}).items()})
    path = Path(path)
    savemat(path, variables, long_field_names=True, do_compression=True, oned_as="column")
    return path


def write_html(runs: Mapping[str, object], path, title: str = "") -> Path:
    """An offline, interactive HTML page of the signals of ``runs`` ({label: a CosimResult, or anything with
    its ``names``, ``time`` and ``values`` (n x len(names))}): one subplot per
    instance (shared time axis), one trace per signal and run, named ``label: instance.variable`` (just the
    signal when there is one run). Needs plotly (:func:`require`)."""
    from plotly.subplots import make_subplots

    instances = []
    for res in runs.values():
        for signal in res.names:
            inst = signal.split(".", 1)[0]
            if inst not in instances:
                instances.append(inst)
    rows = {inst: i + 1 for i, inst in enumerate(instances)}
    fig = make_subplots(rows=max(len(instances), 1), cols=1, shared_xaxes=True, subplot_titles=instances,
                        vertical_spacing=min(0.08, 0.5 / max(len(instances), 1)))
    several = len(runs) > 1
    for label, res in runs.items():
        t = np.asarray(res.time, dtype=float)
        for i, signal in enumerate(res.names):
            inst = signal.split(".", 1)[0]
            fig.add_scatter(x=t, y=np.asarray(res.values[:, i], dtype=float), mode="lines",
                            name=f"{label}: {signal}" if several else signal, legendgroup=inst,
                            row=rows[inst], col=1)
    fig.update_xaxes(title_text="time [s]", row=len(instances), col=1)
    fig.update_layout(title=title, height=260 * max(len(instances), 1) + 120, hovermode="x unified")
    path = Path(path)
    fig.write_html(path, include_plotlyjs=True, full_html=True)
    return path
