"""Patterns from Excellon NC drill files (PCB CAM output), read with gerbonara.

Why gerbonara: it is maintained, pure Python, and reads what real drill
files hold -- metric and inch, decimal and zero-suppressed numbers (LZ/TZ,
with or without a format comment, guessing the implied format from the
coordinates when there is none, as old KiCad files need), modal coordinates,
several tools (duplicates kept apart), plating, and routed slots -- and it
returns typed objects with units, so nothing here parses Excellon itself.

Before gerbonara reads it, the file's statements are checked line by line
(:func:`check_statements`): a file cut short (no end-of-program code, a
coordinate cut mid-number) or holding a command this reader does not know is
refused, naming the line, so that a half-written file is never machined.

What is done with the file:

* units are converted to metres;
* drill hits are targets, in the file's order (or nearest-neighbour order
  within each tool, ``order: nearest``), tools in the file's order;
* routed slots (G00/M15/G01/M16, or G85) are drilled as a row of
  overlapping hits from one end to the other, ``slot_pitch`` tool diameters
  apart (``slots: drill``), or left out (``slots: skip``);
* the board is placed on the slow stage: rotated by ``rotation_deg`` about
  the centre of its holes, then either centred in the stage's range
  (``offset: centre``) or shifted so that file coordinate (0, 0) lands at
  ``offset`` [m]; every target must then be reachable.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

MM = 1e-3
INCH = 25.4e-3

# The Excellon statements this reader accepts (upper case, one per line; ';' starts a comment).
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)"
_COORD = rf"(?:X{_NUMBER})?(?:Y{_NUMBER})?"
_STATEMENTS = re.compile(
    "|".join(
        [
            r"M48|M95|%|M71|M72|M15|M16|M17|M00|M30|G90|G91|G05|G93.*|ICI(?:,ON|,OFF)?|VER,\d|FMAT,\d",
            r"DETECT,(?:ON|OFF)|ATC,(?:ON|OFF)|AFS|BLKD|SBK|SG|TCST,(?:ON|OFF)|OSTOP|RWS|M47,.*",
            r"(?:METRIC|INCH)(?:,(?:LZ|TZ))?(?:,0*\.0*)?",  # units, zeros kept, optional digit format
            rf"T\d+(?:[CFSBHZ]{_NUMBER}?)*",  # a tool definition or selection
            rf"(?:G0[0-3]|G85|R\d+)?{_COORD}(?:G85{_COORD})?",  # a hit, a move, a slot, a repeat
        ]
    )
)
_END_CODES = ("M30", "M00")
_COORDINATE = re.compile(r"(?:G0[0-3]|G85|R\d+)?[XY].*")


@dataclass(frozen=True)
class Params:
    path: str
    offset: Any = "centre"  # 'centre', or [x, y]: where the file's origin goes [m]
    rotation_deg: float = 0.0  # about the centre of the holes, before the offset
    order: str = "file"  # 'file', or 'nearest': nearest neighbour within each tool
    slots: str = "drill"  # 'drill': a row of overlapping hits; 'skip': leave routed slots out
    slot_pitch: float = 0.5  # distance between hits along a slot [tool diameters]

    def __post_init__(self):
        if not isinstance(self.path, str) or not self.path:
            raise ValueError(f"path: must name an Excellon drill file (got {self.path!r})")
        if self.offset != "centre":
            ok = isinstance(self.offset, (list, tuple)) and len(self.offset) == 2
            if not ok or not all(isinstance(v, (int, float)) and np.isfinite(v) for v in self.offset):
                raise ValueError(f"offset: must be 'centre' or [x, y] in metres (got {self.offset!r})")
        if self.order not in ("file", "nearest"):
            raise ValueError(f"order: must be file or nearest (got {self.order!r})")
        if self.slots not in ("drill", "skip"):
            raise ValueError(f"slots: must be drill or skip (got {self.slots!r})")
        if not self.slot_pitch > 0:
            raise ValueError(f"slot_pitch: must be > 0 tool diameters (got {self.slot_pitch})")


@dataclass(frozen=True)
class DrillFile:
    """The holes of a drill file, in the file's coordinates converted to metres."""

    points: np.ndarray  # (J, 2) [m], in the file's order (slots expanded or skipped)
    tool: np.ndarray  # (J,) index into ``diameters``, tools numbered in order of first use
    diameters: np.ndarray  # [m]
    hits: int  # drill hits (flashes)
    slots: int  # routed slots in the file
    unit: str  # the file's unit, 'mm' or 'inch'
    warnings: tuple[str, ...] = field(default=())


def read_drill(path: str | Path, slots: str = "drill", slot_pitch: float = 0.5) -> DrillFile:
    """Read an Excellon file; InputError (one line, naming the file) if it is not a usable one."""
    from gerbonara import ExcellonFile

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such drill file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (expected an Excellon drill file)")
    check_statements(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            drill = ExcellonFile.open(path)
        except Exception as err:  # gerbonara raises several kinds on malformed input
            raise InputError(f"{path}: not a readable Excellon drill file ({_reason(err)})") from None
    notes = tuple(str(w.message).split(": ", 1)[-1] for w in caught)
    objects = list(drill.objects)
    if not objects:
        raise InputError(f"{path}: no holes (not an Excellon drill file, or an empty one)")
    units = {str(o.unit) for o in objects}
    unit = _unit(objects[0].unit, path)
    if len(units) > 1:
        raise InputError(f"{path}: mixes units ({', '.join(sorted(units))})")
    scale = MM if unit == "mm" else INCH
    tool_ids: dict[int, int] = {}
    diameters: list[float] = []
    points, tools = [], []
    n_hits = n_slots = 0
    for obj in objects:
        is_slot = hasattr(obj, "x1")  # a routed slot
        n_slots += is_slot
        n_hits += not is_slot
        if is_slot and slots == "skip":
            continue
        key = id(obj.tool)
        if key not in tool_ids:
            tool_ids[key] = len(diameters)
            diameters.append(float(obj.tool.diameter) * scale)
        t = tool_ids[key]
        if is_slot:
            a = np.array([obj.x1, obj.y1]) * scale
            b = np.array([obj.x2, obj.y2]) * scale
            step = slot_pitch * diameters[t]
            count = max(1, int(np.ceil(np.hypot(*(b - a)) / step))) if step > 0 else 1
            for s in np.linspace(0.0, 1.0, count + 1):
                points.append(a + s * (b - a))
                tools.append(t)
        else:
            points.append(np.array([obj.x, obj.y]) * scale)
            tools.append(t)
    pts = np.array(points, dtype=float)
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{path}: a coordinate is not a finite number")
    return DrillFile(pts, np.array(tools), np.array(diameters), n_hits, n_slots, unit, notes)


def check_statements(path: Path) -> None:
    """InputError naming the line if the file holds an unknown command or does not end with M30 (cut short)."""
    text = path.read_bytes().decode("utf-8", errors="replace")  # only comments may hold non-ASCII
    lines = text.split("\n")
    last = None  # (line number, statement) of the last statement
    for number, raw in enumerate(lines, start=1):
        statement = raw.split(";", 1)[0].strip().upper()
        if not statement:
            continue
        if last is not None and last[1] in _END_CODES:
            raise InputError(f"{path}: line {number}: {statement!r} after the end of program {last[1]} (line {last[0]})")
        if not _STATEMENTS.fullmatch(statement):
            raise InputError(f"{path}: line {number}: unknown or malformed command {_shown(raw)}")
        last = (number, statement)
    if last is None:
        raise InputError(f"{path}: no Excellon statements (only comments)")
    if last[1] not in _END_CODES:
        number, statement = last
        if not text.endswith("\n") and number == len(lines) and _COORDINATE.fullmatch(statement):
            raise InputError(
                f"{path}: line {number}: coordinate {_shown(lines[-1])} is cut mid-number: the file ends there, "
                f"without a newline or the end-of-program code M30 (a truncated file?)"
            )
        raise InputError(
            f"{path}: line {number}: the file ends after {_shown(lines[number - 1])} without the end-of-program "
            f"code M30 (a truncated file?)"
        )


def _shown(raw: str) -> str:
    text = raw.strip()
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _reason(err: Exception) -> str:
    """gerbonara's complaint, cut to its first sentence: 'line N "TEXT": problem'."""
    text = " ".join(str(err).split()) or type(err).__name__
    text = text.split(":", 1)[1].strip() if text.startswith("/") and ":" in text else text
    text = text.replace("('Unknown excellon statement:', ", "unknown statement ").replace("')", "").replace("'", "")
    first = text.split(". ")[0]
    first = f"line {first}" if first[:1].isdigit() else first
    return first if len(first) <= 160 else first[:157] + "..."


def _unit(unit: Any, path: Path) -> str:
    name = str(unit).lower()
    if name in ("mm", "millimeter", "metric"):
        return "mm"
    if name in ("in", "inch"):
        return "inch"
    raise InputError(f"{path}: unknown units (the header must say METRIC or INCH; found {unit!r})")


def nearest_neighbour(points: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """An order that visits each tool's holes nearest-first, tools in their first-use order."""
    order = []
    here = points[0]
    for t in dict.fromkeys(tool.tolist()):
        todo = list(np.flatnonzero(tool == t))
        while todo:
            d = np.hypot(*(points[todo] - here).T)
            k = todo.pop(int(np.argmin(d)))
            order.append(k)
            here = points[k]
    return np.array(order)


def place(points: np.ndarray, params: Params, box: tuple[float, float], source: str | Path) -> np.ndarray:
    """Rotate about the holes' centre and put the board on the stage (centred, or the origin at ``offset``)."""
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    theta = np.deg2rad(params.rotation_deg)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    turned = (points - centre) @ rot.T + centre
    lo, hi = box
    if params.offset == "centre":
        extent = turned.max(axis=0) - turned.min(axis=0)
        if np.any(extent > hi - lo):
            raise InputError(
                f"{source}: the board's holes span {extent[0] * 1e3:.1f} x {extent[1] * 1e3:.1f} mm, more than "
                f"the reachable range {(hi - lo) * 1e3:.1f} mm on each axis"
            )
        mid = (turned.min(axis=0) + turned.max(axis=0)) / 2
        return turned - mid + (lo + hi) / 2
    return turned + np.asarray(params.offset, dtype=float)


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    drill = read_drill(p.path, p.slots, p.slot_pitch)
    points = drill.points
    if p.order == "nearest":
        points = points[nearest_neighbour(points, drill.tool)]
    return place(points, p, box, p.path)
