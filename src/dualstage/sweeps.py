"""Parameter sweeps: named grids or samples of configuration keys, each point a validated configuration.

A sweep (config ``sweeps.NAME``) names patterns, controllers and either a
``grid`` (the Cartesian product of value lists, one per dotted key) or
``samples`` (``n`` points drawn with ``seed`` from a range per key, by a Latin
hypercube or uniformly). :func:`expand` validates every point like a normal
configuration, and checks every set it needs as that set's build would first,
before any work starts, and says which artifacts the sweep
needs: one run per (point, pattern, controller), one admissible set per
distinct set signature (a sweep over delta needs one set, a sweep over nbar
one per value) and one pattern file per distinct pattern signature.

Files (all under ``results/``)::

    sweeps/{name}/points/{point}.yaml              the point's configuration (written by `dualstage sweep-point`)
    sweeps/{name}/runs/{point}/{pattern}/{controller}/   its run directories
    sets/sig-{signature}.npz                       admissible sets, shared by every sweep
    patterns/sig-{signature}/{pattern}.csv         patterns, shared by every sweep
    sweeps/{name}/table.csv, table.parquet, figure.png, recording.rrd

A point is named by a hash of its values, so adding values to a grid reruns
only the new points.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping

import numpy as np

from .config import value_at
from .errors import ConfigError, InputError

RESULTS = Path("results")
METHODS = ("lhs", "uniform")
# the values a pattern file depends on (as the workflow's `pattern` rule)
PATTERN_KEYS = ("limits.position", "sets.steady_state_margin")
# one row per (point, pattern, controller): the swept keys first (by dotted name), then these
COLUMNS = (
    "pattern", "controller", "machining_time_s", "complete", "n_machined", "n_points", "lower_bound_s",
    "time_over_bound", "velocity_excess_tf", "acceleration_excess_tf", "controller_median_ms", "controller_p99_ms",
    "fallbacks", "set_rows", "set_s", "run_dir",
)  # fmt: skip


@dataclass(frozen=True)
class Samples:
    """``n`` points drawn with ``seed`` from [lo, hi] per key (integers where the configured value is one)."""

    n: int
    seed: int
    method: str
    ranges: Mapping[str, tuple[float, float]]

    def as_config(self) -> dict[str, Any]:
        return {"n": self.n, "seed": self.seed, "method": self.method, "ranges": {k: list(v) for k, v in self.ranges.items()}}


@dataclass(frozen=True)
class Sweep:
    """One configured sweep: patterns x controllers x points (a grid or samples)."""

    name: str
    patterns: tuple[str, ...]
    controllers: tuple[str, ...]
    grid: Mapping[str, tuple[Any, ...]] | None
    samples: Samples | None

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept dotted keys, in the order configured."""
        return tuple(self.grid if self.grid is not None else self.samples.ranges)

    def as_config(self) -> dict[str, Any]:
        """The sweep as configured (for the effective configuration and signatures)."""
        out: dict[str, Any] = {"patterns": list(self.patterns), "controllers": list(self.controllers)}
        if self.grid is not None:
            out["grid"] = {k: list(v) for k, v in self.grid.items()}
        else:
            out["samples"] = self.samples.as_config()
        return out


def from_spec(name: str, spec: Mapping[str, Any], patterns: tuple[str, ...], controllers: tuple[str, ...]) -> Sweep:
    """A :class:`Sweep` from its schema-checked mapping (``patterns``, ``controllers``: checked names)."""
    where = f"sweeps.{name}"
    if ("grid" in spec) == ("samples" in spec):
        raise ConfigError(f"config key '{where}': give either grid or samples (got {'both' if 'grid' in spec else 'neither'})")
    keys = list(spec["grid"] if "grid" in spec else spec["samples"]["ranges"])
    for key in keys:
        if key == "sweeps" or key.startswith("sweeps."):
            raise ConfigError(f"config key '{where}': a sweep cannot sweep '{key}'")
    if "grid" in spec:
        return Sweep(name, patterns, controllers, MappingProxyType({k: tuple(v) for k, v in spec["grid"].items()}), None)
    s = spec["samples"]
    ranges = {}
    for key, (lo, hi) in s["ranges"].items():
        if not lo < hi:
            raise ConfigError(f"config key '{where}.samples.ranges.{key}': must be [lower, upper] with lower < upper (got [{lo}, {hi}])")
        ranges[key] = (lo, hi)
    samples = Samples(int(s["n"]), int(s["seed"]), str(s.get("method", "lhs")), MappingProxyType(ranges))
    return Sweep(name, patterns, controllers, None, samples)


def point_values(sweep: Sweep, base: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The swept values of every point, in order: the grid's product, or the seeded draw.

    A sampled key whose configured value in ``base`` is an integer is drawn as
    an integer from lo..hi (inclusive); any other as a float in [lo, hi).
    """
    if sweep.grid is not None:
        keys = list(sweep.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*sweep.grid.values())]
    s = sweep.samples
    keys = list(s.ranges)
    if s.method == "lhs":
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=len(keys), rng=np.random.default_rng(s.seed)).random(s.n)
    else:
        unit = np.random.default_rng(s.seed).random((s.n, len(keys)))
    points = []
    for row in unit:
        values = {}
        for key, u in zip(keys, row):
            lo, hi = s.ranges[key]
            configured = value_at(base, key)
            if isinstance(configured, int) and not isinstance(configured, bool):
                values[key] = int(min(np.floor(lo + u * (hi - lo + 1)), hi))
            else:
                values[key] = float(lo + u * (hi - lo))
        points.append(values)
    return points


def point_id(values: Mapping[str, Any]) -> str:
    """A point's name: a hash of its values (stable when other points are added or removed)."""
    return "p" + hashlib.sha256(json.dumps(dict(values), sort_keys=True).encode()).hexdigest()[:12]


def point_json(values: Mapping[str, Any]) -> str:
    """A point's values as JSON (what `dualstage sweep-point --point` reads; exact for floats)."""
    return json.dumps(dict(values), sort_keys=False)


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its swept values and its validated configuration."""

    sweep: str
    id: str
    values: Mapping[str, Any]
    cfg: Any  # dualstage.config.Config

    @property
    def path(self) -> Path:
        """Its configuration file."""
        return point_path(self.sweep, self.id)

    def label(self) -> str:
        return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.values.items())


@dataclass(frozen=True)
class SetNeed:
    """An admissible set a run needs: its signature (the artifact's name) and horizon."""

    signature: str
    nbar: int


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a point, a pattern and a controller, with the artifacts it reads."""

    point: Point
    pattern: str
    controller: str
    pattern_signature: str
    sets: tuple[SetNeed, ...]

    @property
    def path(self) -> Path:
        return run_path(self.point.sweep, self.point.id, self.pattern, self.controller)

    @property
    def pattern_file(self) -> Path:
        return pattern_path(self.pattern_signature, self.pattern)

    @property
    def set_files(self) -> tuple[Path, ...]:
        return tuple(set_path(s.signature) for s in self.sets)


@dataclass(frozen=True)
class Expansion:
    """A sweep's points and runs, and the distinct sets and patterns they share."""

    sweep: Sweep
    points: tuple[Point, ...]
    runs: tuple[RunSpec, ...]

    def point(self, pid: str) -> Point:
        return next(p for p in self.points if p.id == pid)

    def sets(self) -> dict[str, int]:
        """Distinct admissible sets: signature -> nbar (the workflow builds each from :func:`point_for`)."""
        return {need.signature: need.nbar for run in self.runs for need in run.sets}

    def patterns(self) -> dict[tuple[str, str], Point]:
        """Distinct pattern files: (signature, pattern) -> a point that reads it (its pattern's parameters)."""
        out: dict[tuple[str, str], Point] = {}
        for run in self.runs:
            out.setdefault((run.pattern_signature, run.pattern), run.point)
        return out

    def summary(self) -> str:
        return (
            f"sweep '{self.sweep.name}': {len(self.points)} points x {len(self.sweep.patterns)} patterns x "
            f"{len(self.sweep.controllers)} controllers = {len(self.runs)} runs; {len(self.sets())} distinct "
            f"admissible sets, {len(self.patterns())} distinct pattern files"
        )


def point_path(sweep: str, pid: str) -> Path:
    return RESULTS / "sweeps" / sweep / "points" / f"{pid}.yaml"


def run_path(sweep: str, pid: str, pattern: str, controller: str) -> Path:
    return RESULTS / "sweeps" / sweep / "runs" / pid / pattern / controller


def set_path(signature: str) -> Path:
    return RESULTS / "sets" / f"sig-{signature}.npz"


def pattern_path(signature: str, pattern: str) -> Path:
    return RESULTS / "patterns" / f"sig-{signature}" / f"{pattern}.csv"


def base_config(cfg) -> dict[str, Any]:
    """The configuration a point starts from: ``cfg`` as plain data, without its sweeps."""
    data = cfg.to_dict()
    data.pop("sweeps", None)
    return data


def point_config(base: Mapping[str, Any], values: Mapping[str, Any]):
    """The validated configuration of one point (a :class:`~dualstage.config.Config`)."""
    from .config import load_config

    return load_config(base, overrides=dict(values))


def expand(cfg, name: str) -> Expansion:
    """Every point of sweep ``name`` validated, and its runs with the set and pattern files they read.

    Each distinct set is also checked as its build would first check it
    (:func:`dualstage.sets.bounds_at_instants`, V' inside the Y imposed at
    the T_p instants, for every axis with a set of its own: tens of milliseconds), so
    a point whose set cannot be built stops the sweep before its first job.

    Raises
    ------
    ConfigError
        Naming the sweep, the point's values and what is wrong, at the first
        bad point (nothing has been written).
    """
    from .sets import bounds_at_instants, params_signature, set_axes, set_params
    from .workflow import horizons

    sweep = cfg.sweeps[name]
    base = base_config(cfg)
    points, runs, checked = [], [], set()
    for values in point_values(sweep, base):
        pid = point_id(values)
        label = ", ".join(f"{k}={v!r}" for k, v in values.items())
        try:
            pcfg = point_config(base, values)
        except ConfigError as err:
            raise ConfigError(f"sweep '{name}', point {label}: {err}") from None
        point = Point(name, pid, MappingProxyType(dict(values)), pcfg)
        points.append(point)
        data = pcfg.to_dict()
        for pattern in sweep.patterns:
            picked = {"pattern": data["patterns"][pattern], **{k: value_at(data, k) for k in PATTERN_KEYS}}
            psig = hashlib.sha256(json.dumps(picked, sort_keys=True).encode()).hexdigest()[:16]
            for controller in sweep.controllers:
                needs = tuple(SetNeed(params_signature(set_params(pcfg, n)), n) for n in horizons(pcfg, controller))
                for need in (n for n in needs if n.signature not in checked):
                    try:
                        for axis in set_axes(pcfg):
                            bounds_at_instants(pcfg, axis, need.nbar)
                    except InputError as err:
                        raise ConfigError(f"sweep '{name}', point {label}: {err}") from None
                    checked.add(need.signature)
                runs.append(RunSpec(point, pattern, controller, psig, needs))
    if len({p.id for p in points}) < len(points):
        raise ConfigError(f"config key 'sweeps.{name}': two points have the same values")
    return Expansion(sweep, tuple(points), tuple(runs))


# -- the table -------------------------------------------------------------------------------


def point_for(cfg, artifact: str | Path) -> Point:
    """A point of a configured sweep whose runs read ``artifact`` (a set or pattern file of :func:`set_path`,
    :func:`pattern_path`): any one builds it, as the file depends only on the values its signature hashes.

    The workflow builds a shared artifact from the configuration this writes, not from a point's own
    file, so that which point comes first (adding a grid value, running sweeps alone or together)
    never changes the artifact rule's input and never rebuilds it.

    Raises
    ------
    ConfigError
        If no configured sweep reads it.
    """
    target = Path(artifact)
    for name in cfg.sweeps:
        for run in expand(cfg, name).runs:
            if target == run.pattern_file or target in run.set_files:
                return run.point
    raise ConfigError(f"{artifact}: no configured sweep reads this set or pattern file")


def finished(expansion: Expansion) -> Expansion:
    """The expansion restricted to the runs whose run directory is in place."""
    runs = tuple(r for r in expansion.runs if (r.path / "run.json").exists())
    return Expansion(expansion.sweep, tuple(p for p in expansion.points if any(r.point is p for r in runs)), runs)



def row(run, spec: RunSpec, keys: Iterable[str], set_info: Mapping[str, Mapping[str, float]]) -> dict[str, Any]:
    """The table row of one finished run: the swept values as the run recorded them, then :data:`COLUMNS`."""
    from .compare import row as comparison_row

    m, info = run.metrics, run.info
    own = {
        "n_machined": m["n_machined"],
        "n_points": info["n_points"],
        "set_rows": sum(set_info[s.signature]["rows"] for s in spec.sets),
        "set_s": sum(set_info[s.signature]["seconds"] for s in spec.sets),
        "run_dir": str(spec.path),
    }
    shown = comparison_row(run)  # the rest as the comparison table has it (excess clipped at 0, times in ms)
    out = {key: value_at(info["config"], key) for key in keys}
    out.update({c: own[c] if c in own else shown[c] for c in COLUMNS})
    return out


def set_summary(signatures: Iterable[str]) -> dict[str, dict[str, float]]:
    """Irredundant rows and compute time [s] of each set artifact, by signature."""
    from .sets import load

    out = {}
    for sig in signatures:
        aset = load(set_path(sig))
        out[sig] = {"rows": aset.rows_after, "seconds": aset.timings["total_s"]}
    return out


def table(expansion: Expansion, runs) -> "pd.DataFrame":  # noqa: F821
    """One row per (point, pattern, controller), in the sweep's order; ``runs`` read in the same order."""
    import pandas as pd

    set_info = set_summary(expansion.sets())
    keys = expansion.sweep.keys
    rows = [row(run, spec, keys, set_info) for run, spec in zip(runs, expansion.runs)]
    return pd.DataFrame(rows, columns=[*keys, *COLUMNS])


def write_table(df, out_dir: Path) -> list[Path]:
    """``table.csv`` and ``table.parquet`` in ``out_dir`` (atomically)."""
    from .io import atomic_file

    out_dir.mkdir(parents=True, exist_ok=True)
    csv, parquet = out_dir / "table.csv", out_dir / "table.parquet"
    with atomic_file(csv) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")
    with atomic_file(parquet) as tmp:
        df.to_parquet(tmp, index=False)
    return [csv, parquet]


def _setting(key: str, value: Any) -> str:
    """key=value for a figure's legend or title, floats to 4 significant digits."""
    return f"{key}={value:.4g}" if isinstance(value, float) else f"{key}={value}"


# rows of the figure: (column, axis label, companion column or None, log scale)
FIGURE_ROWS = (
    ("machined_pct", "points machined [%]\n(< 100: stuck or out of time)", None, False),
    ("machining_time_s", "machining time [s], complete runs\n(dashed black: lower bound)", "lower_bound_s", False),
    ("controller_median_ms", "controller step [ms]\n(median; dotted: p99)", "controller_p99_ms", True),
    ("set_s", "admissible set(s) [s]", None, False),
)


def figure(df, sweep: Sweep, path: Path) -> Path:
    """Each metric of :data:`FIGURE_ROWS` against each swept key: one line per controller (and pattern).

    With several keys, the other keys' values make separate lines of the same
    colour (lighter for later values); sampled sweeps are drawn as points. A
    stuck run has no machining time: its point is left out. A key with one
    value in the table (set for the sweep's points only) is no axis: the title
    names it.
    """
    from .palette import REFERENCE, colour
    from .plots import plt, save

    keys = [k for k in sweep.keys if df[k].nunique() > 1] or list(sweep.keys[:1])
    fixed = [k for k in sweep.keys if k not in keys]
    df = df.assign(machined_pct=100.0 * df["n_machined"] / df["n_points"])
    markers = dict(zip(sweep.patterns, "os^vDP*X"))
    line = "-" if sweep.grid is not None else "none"
    fig, axes = plt.subplots(len(FIGURE_ROWS), len(keys), figsize=(5.6 * len(keys), 3.2 * len(FIGURE_ROWS)), squeeze=False, sharex="col")
    for c, key in enumerate(keys):
        others = [k for k in keys if k != key]
        for (pattern, controller), group in df.groupby(["pattern", "controller"], sort=False):
            subsets = list(group.groupby(others, sort=True)) if others and sweep.grid is not None else [((), group)]
            for i, (other, lines) in enumerate(subsets):
                lines = lines.sort_values(key)
                other = other if isinstance(other, tuple) else (other,)
                tag = ", ".join(_setting(k, v) for k, v in zip(others, other))
                style = dict(color=colour(controller), marker=markers[pattern], ms=4, alpha=1.0 - 0.6 * i / max(len(subsets) - 1, 1))
                label = f"{controller} on {pattern}" + (f" ({tag})" if tag else "")
                for r, (metric, _, companion, _) in enumerate(FIGURE_ROWS):
                    ax = axes[r, c]
                    y = lines[metric].where(lines["complete"]) if metric == "machining_time_s" else lines[metric]
                    ax.plot(lines[key], y, ls=line, label=label, **style)
                    if companion == "lower_bound_s":
                        ax.plot(lines[key], lines[companion], ls="--" if sweep.grid is not None else "none", color=REFERENCE,
                                lw=0.8, marker=markers[pattern], ms=2, alpha=style["alpha"])  # fmt: skip
                    elif companion:
                        ax.plot(lines[key], lines[companion], ls=":" if sweep.grid is not None else "none", lw=0.9,
                                marker=".", ms=2, color=style["color"], alpha=style["alpha"])  # fmt: skip
        for r, (_, ylabel, _, log) in enumerate(FIGURE_ROWS):
            ax = axes[r, c]
            ax.set_ylabel(ylabel, fontsize=8)
            ax.grid(alpha=0.3)
            if log:
                ax.set_yscale("log")
        axes[-1, c].set_xlabel(key)
        axes[0, c].legend(fontsize=6.5, loc="best")
    held = ", ".join(_setting(k, df[k].iloc[0]) for k in fixed)
    fig.suptitle(f"sweep {sweep.name}: {len(df)} runs" + (f" ({held})" if held else ""))
    fig.tight_layout()
    return save(fig, path)
