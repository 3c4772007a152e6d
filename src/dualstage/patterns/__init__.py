"""Patterns of target points (c_j^x, c_j^y), eq. (7), in machining order.

A pattern is an array of shape (J, 2), columns x and y in metres, in the slow
stage's coordinates. Families are generated from a seed (one module each) or
read from a user's file (:mod:`.files`). Every family module defines a frozen
``Params`` dataclass and ``generate(params, box, rng) -> ndarray``; the registry
below maps a family name to its module.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError, InputError, did_you_mean
from . import excellon, files, paper_like, pcb, raster, spiral

FAMILIES = {
    "paper_like": paper_like,
    "pcb": pcb,
    "spiral": spiral,
    "raster": raster,
    "csv": files,
    "excellon": excellon,
}
DRILL_SUFFIXES = (".drl", ".xln", ".exc", ".drd", ".nc")

__all__ = ["FAMILIES", "validate_params", "make_pattern", "check_reachable", "read_csv", "write_csv", "read_pattern_file"]

read_csv = files.read_csv
write_csv = files.write_csv


def validate_params(name: str, spec: Mapping[str, Any]) -> dict[str, Any]:
    """Check a pattern entry of the configuration against its family's parameters.

    Returns the parameters with defaults filled in; raises ConfigError naming
    ``patterns.<name>.<key>`` otherwise.
    """
    family = spec.get("family")
    if family not in FAMILIES:
        raise ConfigError(
            f"config key 'patterns.{name}.family': must be one of {', '.join(FAMILIES)} (got {family!r}"
            f"{did_you_mean(family, FAMILIES)})"
        )
    params_cls = FAMILIES[family].Params
    allowed = {f.name for f in dataclasses.fields(params_cls)}
    given = {k: v for k, v in spec.items() if k != "family"}
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise ConfigError(
            f"config key 'patterns.{name}.{unknown[0]}': unknown parameter for family {family} "
            f"(allowed: {', '.join(sorted(allowed))}{did_you_mean(unknown[0], allowed)})"
        )
    try:
        params = params_cls(**given)
    except TypeError as err:  # a required parameter is missing
        raise ConfigError(f"config key 'patterns.{name}': {err}") from None
    except ValueError as err:
        raise _param_error(name, err) from None
    return dataclasses.asdict(params)


def _param_error(name: str, err: ValueError) -> ConfigError:
    """Families raise ValueError("<key>: <problem>"); name the full configuration key."""
    key, _, problem = str(err).partition(": ")
    return ConfigError(f"config key 'patterns.{name}.{key}': {problem}")


def make_pattern(name: str, family: str, params: Mapping[str, Any], box: tuple[float, float]) -> np.ndarray:
    """Generate (or read) a pattern and check that every point is reachable.

    Parameters
    ----------
    name
        The pattern's name (for error messages: ``patterns.<name>.<key>``).
    family
        A key of :data:`FAMILIES`.
    params
        The family's parameters (as validated by :func:`validate_params`).
    box
        The slow stage's reachable range [lo, hi] of each axis [m]; generated
        patterns keep their ``margin`` from it.

    Returns
    -------
    numpy.ndarray
        Shape (J, 2), columns x and y [m], in machining order.
    """
    module = FAMILIES[family]
    p = module.Params(**params)
    rng = np.random.default_rng(getattr(p, "seed", 0))
    try:
        points = np.ascontiguousarray(module.generate(p, box, rng), dtype=float)
    except ValueError as err:
        raise _param_error(name, err) from None
    check_reachable(points, box, getattr(p, "path", f"pattern {name}"))
    return points


def check_reachable(points: np.ndarray, box: tuple[float, float], source: str | Path, lines: np.ndarray | None = None) -> None:
    """Raise InputError naming the first point outside the reachable range ``box``.

    A target is reachable when the slow stage can hold still under it, with
    the fast stage centred: inside V' (eq. 5) on both axes. Then the
    minimal-motion reference of eq. (20) stays inside V' too, since the
    shortest path through the tube never leaves the targets' hull.
    """
    lo, hi = box
    bad = np.flatnonzero(((points < lo) | (points > hi)).any(axis=1))
    if bad.size:
        j = int(bad[0])
        x, y = points[j]
        where = f"line {lines[j]}: point {j}" if lines is not None else f"point {j}"
        raise InputError(
            f"{source}: {where} (x={x:.6g}, y={y:.6g}) is outside the reachable range "
            f"[{lo:.6g}, {hi:.6g}] m on both axes ({bad.size} such points)"
        )


def read_pattern_file(path: str | Path, box: tuple[float, float]) -> np.ndarray:
    """A user's pattern file: a CSV (x,y in metres) or an Excellon drill file (placed centred, file order).

    Every point must be reachable; InputError otherwise, naming the file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    lines = None
    if suffix == ".csv":
        points, lines = files.read_csv_lines(path)
    elif suffix in DRILL_SUFFIXES:
        params = excellon.Params(path=str(path))
        points = excellon.generate(params, box, np.random.default_rng(0))
    else:
        raise InputError(
            f"{path}: unknown pattern file type {path.suffix!r} (expected .csv, or an Excellon drill file: "
            f"{', '.join(DRILL_SUFFIXES)})"
        )
    check_reachable(points, box, path, lines)
    return points
