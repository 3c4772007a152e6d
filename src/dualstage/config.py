"""The one typed configuration: validated YAML turned into frozen dataclasses.

The dataclasses are the one source of truth: the mapping is read once, and
what a run records (run.json, a set's parameters, the workflow's signatures)
is :meth:`Config.to_dict`, derived from them -- so a variant made with
``dataclasses.replace`` records its own values. :func:`load_config` validates
against the JSON schema (``schema/config.schema.yaml``, also used by the
Snakemake workflow), then checks what a schema cannot say (lower < upper,
eps < delta, ...), and raises :class:`~dualstage.errors.ConfigError` with a
one-line message naming the key. Why dataclasses and a schema rather than
pydantic: docs/design.md "Configuration".
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from collections.abc import Mapping
from typing import Any, get_type_hints

import jsonschema
import numpy as np
import yaml

from .errors import ConfigError, did_you_mean

log = logging.getLogger(__name__)

# config/config.yaml, shipped inside the package too (schema/default_config.yaml links to it)
DEFAULT_CONFIG = Path(str(resources.files("dualstage").joinpath("schema/default_config.yaml")))
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser when built with it: same safe subset, ~10x faster


@dataclass(frozen=True)
class Timing:
    """Sampling periods: T_s (slow stage), T_p = T_s/N (prediction), T_f = T_s/M."""

    Ts: float
    M: int
    N: int

    @property
    def Tp(self) -> float:
        return self.Ts / self.N

    @property
    def Tf(self) -> float:
        return self.Ts / self.M


@dataclass(frozen=True)
class Limits:
    """The slow-stage output constraint set Y of eq. (10), per axis."""

    position: tuple[float, float]
    velocity: tuple[float, float]
    acceleration: tuple[float, float]

    @property
    def z_lo(self) -> np.ndarray:
        """Lower bounds of z = (y, dy/dt, d2y/dt2)."""
        return np.array([self.position[0], self.velocity[0], self.acceleration[0]])

    @property
    def z_hi(self) -> np.ndarray:
        """Upper bounds of z = (y, dy/dt, d2y/dt2)."""
        return np.array([self.position[1], self.velocity[1], self.acceleration[1]])

    def tighter(self, quantity: str) -> float:
        """The smaller magnitude of the two-sided ``velocity`` or ``acceleration`` limit (lower < 0 < upper): where
        only |v| or the larger excess of the two sides is known, the limit that is exact on its side and never
        understates the other."""
        lo, hi = getattr(self, quantity)
        return min(-lo, hi)


@dataclass(frozen=True)
class Stroke:
    """Fast-stage stroke delta (11) and the reference tightening eps (20)."""

    delta: float
    eps: float

    @property
    def half_width(self) -> float:
        """delta - eps: the half width of the reference's tube |c-hat_j - c_j| <= delta - eps, eq. (20)."""
        return self.delta - self.eps


@dataclass(frozen=True)
class SlowStage:
    """The default slow stage: a closed-loop second-order servo (plant.slow.model: second_order)."""

    natural_frequency_hz: float
    damping: float

    def as_config(self) -> dict[str, Any]:
        return {"model": "second_order", "natural_frequency_hz": self.natural_frequency_hz, "damping": self.damping}


Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class LTIStage:
    """Any other slow-stage model, as configured (``form``) and as its checked minimal realisation.

    Command to position, y = C x + D u, stable, unit DC gain, relative degree
    >= 2 (so D = 0); ``notes`` says what was reduced or scaled to get there;
    ``given`` is the model as configured, as JSON text (what is recorded and
    signed; text keeps the model hashable). ``realised``: A, B, C, D are
    already in the coordinates the package uses (a perturbed model,
    :func:`dualstage.plant.perturbed`), not to be realised again.
    """

    form: str
    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix
    given: str
    notes: tuple[str, ...] = ()
    realised: bool = False

    def as_config(self) -> dict[str, Any]:
        return json.loads(self.given)

    @property
    def order(self) -> int:
        return len(self.A)


SlowModel = SlowStage | LTIStage


@dataclass(frozen=True)
class FastStage:
    time_constant_s: float


@dataclass(frozen=True)
class Plant:
    """Slow stage of the x axis (``slow``), of the y axis (``slow_y``, default: the same) and the fast stage."""

    slow: SlowModel
    fast: FastStage
    slow_y: SlowModel | None = None

    def slow_axis(self, axis: int) -> SlowModel:
        """The slow-stage model of axis 0 (x) or 1 (y)."""
        return self.slow_y if axis == 1 and self.slow_y is not None else self.slow

    def as_config(self) -> dict[str, Any]:
        return {"slow": self.slow, "fast": self.fast, **({"slow_y": self.slow_y} if self.slow_y is not None else {})}


@dataclass(frozen=True)
class Governor:
    """ECG horizon and weights of eq. (17): Q-bar = Q I_(nbar N), R-bar = R."""

    nbar: int
    Q: float
    R: float


@dataclass(frozen=True)
class Sets:
    steady_state_margin: float
    intersample: str
    max_steps: int
    intersample_points: int = 1  # with 'hull' (>= 2) or 'tightened': Y imposed at this many points per T_p interval


@dataclass(frozen=True)
class Tolerances:
    solver: float
    verify: float
    accept: float
    stroke_box_margin: float


@dataclass(frozen=True)
class Mismatch:
    """Relative errors of the simulated plant's natural frequency and damping against the model."""

    natural_frequency: float = 0.0
    damping: float = 0.0


@dataclass(frozen=True)
class Noise:
    """Standard deviations of the Gaussian noise on the measured state."""

    position: float = 0.0
    velocity: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class Simulation:
    time_limit_s: float
    initial_state: str
    machining: str = "greedy"  # 'greedy' or 'planned' (dualstage.simulate)
    mismatch: Mismatch = Mismatch()
    noise: Noise = Noise()


@dataclass(frozen=True)
class Robust:
    """The bounds the admissible set is made robust to (all 0: the nominal set)."""

    natural_frequency: float = 0.0
    damping: float = 0.0
    noise_position: float = 0.0
    noise_velocity: float = 0.0

    @property
    def active(self) -> bool:
        return any((self.natural_frequency, self.damping, self.noise_position, self.noise_velocity))


@dataclass(frozen=True)
class Study:
    """The mismatch and noise sweep."""

    pattern: str
    controller: str
    natural_frequency: tuple[float, ...]
    damping: tuple[float, ...]
    noise_position: tuple[float, ...]
    robust_bound: Robust


@dataclass(frozen=True)
class PatternSpec:
    """A named pattern: its family and the family's (validated) parameters."""

    name: str
    family: str
    params: Mapping[str, Any]

    def as_config(self) -> dict[str, Any]:
        return {"family": self.family, **self.params}


@dataclass(frozen=True)
class ControllerSpec:
    """A named controller: its registered kind and the kind's (validated) parameters."""

    name: str
    kind: str
    params: Any

    def as_config(self) -> dict[str, Any]:
        return {"kind": self.kind, **plain(self.params)}


@dataclass(frozen=True)
class Selection:
    """The patterns and controllers the workflow runs (names, in configuration order)."""

    patterns: tuple[str, ...]
    controllers: tuple[str, ...]


@dataclass(frozen=True)
class Extensions:
    """A user's own controllers (modules), Snakemake rules and the runs those rules write."""

    controller_modules: tuple[str, ...]
    rules: tuple[str, ...]
    runs: tuple[str, ...]


@dataclass(frozen=True)
class Reference:
    methods: tuple[str, ...]


@dataclass(frozen=True)
class Config:
    """The whole configuration; build it with :func:`load_config`."""

    timing: Timing
    limits: Limits
    stroke: Stroke
    plant: Plant
    governor: Governor
    sets: Sets
    tolerances: Tolerances
    simulation: Simulation
    robust: Robust
    study: Study
    patterns: Mapping[str, PatternSpec]
    controllers: Mapping[str, ControllerSpec]
    select: Selection
    extensions: Extensions
    default_pattern: str
    default_controller: str
    reference: Reference
    sweeps: Mapping[str, Any]  # name -> dualstage.sweeps.Sweep

    @property
    def reference_range(self) -> tuple[float, float]:
        """Positions the slow stage can hold at rest: V' of eq. (5)."""
        m = self.sets.steady_state_margin
        return (self.limits.position[0] + m, self.limits.position[1] - m)

    @property
    def box_half_width(self) -> float:
        """delta - stroke_box_margin: the half width of the stroke boxes S_k, |y_s - c_j| <= delta - margin; (15)."""
        return self.stroke.delta - self.tolerances.stroke_box_margin

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain data, in the layout of config.yaml (for artifacts, run.json, signatures)."""
        return plain(self)


def plain(value: Any) -> Any:
    """Dataclasses (through ``as_config`` where they have one), mappings and tuples as JSON-ready dicts and lists."""
    if hasattr(value, "as_config"):
        return plain(value.as_config())
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


@cache
def schema() -> dict[str, Any]:
    """The JSON schema of the configuration (shared with the workflow)."""
    text = resources.files("dualstage").joinpath("schema/config.schema.yaml").read_text()
    return yaml.safe_load(text)


def value_at(data: Mapping[str, Any], key: str, default: Any = None) -> Any:
    """The value at a dotted ``key`` of a nested mapping (``default`` if a part is missing)."""
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return default
        node = node[part]
    return node


def expand_dotted(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Turn ``{"stroke.delta": 0.02}`` into ``{"stroke": {"delta": 0.02}}``.

    Lets ``dualstage ... --set stroke.delta=0.02`` reach a nested value.
    """
    nested: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = key.split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"config key '{key}': conflicts with another override")
        node[parts[-1]] = value
    return nested


def merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive merge; dotted keys in ``overrides`` are expanded first."""
    out = copy.deepcopy(dict(base))
    for key, value in expand_dotted(overrides).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) and not _switches_model(out[key], value):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def _switches_model(base: Mapping[str, Any], override: Mapping[str, Any]) -> bool:
    """A mapping naming another ``model`` (plant.slow) replaces the default one: its keys do not mix."""
    return "model" in override and override["model"] != base.get("model")


@cache
def _default_data() -> dict[str, Any]:
    """The packaged defaults, parsed once per process (a sweep validates every point over them);
    callers get copies (``merge`` deep-copies its base)."""
    return read_yaml(DEFAULT_CONFIG) if DEFAULT_CONFIG.exists() else {}


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping, with a one-line error naming the file."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_YAML_LOADER)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise ConfigError(f"{path}:{where} not valid YAML") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a YAML mapping of configuration keys")
    return data


def load_config(
    source: str | Path | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Config:
    """Validate a configuration and return it as frozen dataclasses.

    Parameters
    ----------
    source
        A YAML file, an already-loaded mapping, or None for the default
        ``config/config.yaml``. A file that sets only some keys is merged over
        the default one.
    overrides
        Extra values, dotted keys allowed (``{"governor.nbar": 20}``).

    Raises
    ------
    ConfigError
        With a one-line message naming the key and its allowed range.
    """
    base = _default_data()
    if source is None:
        data = base
    elif isinstance(source, Mapping):
        data = merge(base, source) if base else dict(source)
    else:
        data = merge(base, read_yaml(source))
    data = merge(data, overrides or {})
    _validate_schema(data)
    return _build(data)


@cache
def _validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(schema())


def _validate_schema(data: Mapping[str, Any]) -> None:
    errors = sorted(_validator().iter_errors(data), key=lambda e: list(map(str, e.absolute_path)))
    if not errors:
        return
    err = jsonschema.exceptions.best_match(errors)
    key = ".".join(str(p) for p in err.absolute_path) or "<top level>"
    raise ConfigError(f"config key '{key}': {_describe(err)}")


def _describe(err: jsonschema.ValidationError) -> str:
    """A short, one-line description of a schema violation with its allowed range."""
    v, inst = err.validator, err.instance
    if v == "exclusiveMinimum":
        return f"must be > {err.validator_value} (got {inst!r})"
    if v == "minimum":
        return f"must be >= {err.validator_value} (got {inst!r})"
    if v == "maximum":
        return f"must be <= {err.validator_value} (got {inst!r})"
    if v == "enum":
        return f"must be one of {', '.join(map(str, err.validator_value))} (got {inst!r})"
    if v == "type":
        return f"must be of type {err.validator_value} (got {inst!r})"
    if v == "required":
        return err.message.replace("'", "").replace(" is a required property", " is required")
    if v == "additionalProperties":
        known = err.schema.get("properties", {})
        unexpected = [k for k in inst if k not in known] if isinstance(inst, Mapping) else []
        hint = did_you_mean(unexpected[0], known) if unexpected else ""
        return f"unknown key ({err.message.split('(')[-1].rstrip(')')}{hint})"
    if v in ("minItems", "maxItems"):
        return f"must be a pair [lower, upper] (got {inst!r})"
    return err.message.splitlines()[0]


def _interval(pair: tuple[float, float], key: str, *, straddle_zero: bool = False) -> None:
    lo, hi = pair
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ConfigError(f"config key '{key}': must be [lower, upper] with lower < upper (got [{lo}, {hi}])")
    if straddle_zero and not (lo < 0.0 < hi):
        raise ConfigError(f"config key '{key}': must satisfy lower < 0 < upper (got [{lo}, {hi}])")


def _typed(hint: Any, value: Any) -> Any:
    """``value`` (schema-valid) as the field type ``hint``: a nested dataclass, a tuple, a float, an int, a str."""
    if dataclasses.is_dataclass(hint):
        return _section(hint, value)
    if getattr(hint, "__origin__", None) is tuple:
        args = hint.__args__
        items = [args[0]] * len(value) if args[-1] is Ellipsis else args  # tuple[float, ...] or tuple[float, float]
        return tuple(_typed(a, v) for a, v in zip(items, value))
    return hint(value) if hint in (float, int, str) else value


@cache
def _hints(cls: type) -> dict[str, Any]:
    """A dataclass's field types, evaluated once (the annotations are strings: ``from __future__``)."""
    return get_type_hints(cls)


def _section(cls: type, data: Mapping[str, Any]) -> Any:
    """A configuration section's dataclass from its (schema-valid) mapping; absent keys take the defaults."""
    hints = _hints(cls)
    return cls(**{f.name: _typed(hints[f.name], data[f.name]) for f in dataclasses.fields(cls) if f.name in data})


def _one_of(value: str, names: Mapping[str, Any], key: str) -> None:
    if value not in names:
        raise ConfigError(f"config key '{key}': must be one of {', '.join(names)} (got {value!r})")


OWN_BUILDERS = ("plant", "patterns", "controllers", "select", "sweeps")  # sections built by hand below; the rest by type


def _build(data: Mapping[str, Any]) -> Config:
    from .patterns import validate_params  # patterns know their own parameters

    hints = _hints(Config)
    c = {f.name: _typed(hints[f.name], data[f.name]) for f in dataclasses.fields(Config) if f.name not in OWN_BUILDERS}
    limits, stroke, sets, tol = c["limits"], c["stroke"], c["sets"], c["tolerances"]
    for q in ("position", "velocity", "acceleration"):
        _interval(getattr(limits, q), f"limits.{q}", straddle_zero=q != "position")
    if stroke.eps >= stroke.delta:
        raise ConfigError(f"config key 'stroke.eps': must be < stroke.delta = {stroke.delta} (got {stroke.eps})")
    span = limits.position[1] - limits.position[0]
    if not sets.steady_state_margin < span / 2:
        raise ConfigError(
            f"config key 'sets.steady_state_margin': must be < half the position range = {span / 2} "
            f"(got {sets.steady_state_margin})"
        )
    if sets.intersample == "hull" and sets.intersample_points < 2:
        raise ConfigError(f"config key 'sets.intersample_points': must be >= 2 with intersample: hull (got {sets.intersample_points})")
    if not tol.stroke_box_margin < stroke.eps:
        raise ConfigError(
            f"config key 'tolerances.stroke_box_margin': must be < stroke.eps = {stroke.eps} so the reference "
            f"lies strictly inside the stroke boxes (got {tol.stroke_box_margin})"
        )
    if not tol.accept < tol.stroke_box_margin:
        raise ConfigError(
            f"config key 'tolerances.accept': must be < tolerances.stroke_box_margin = {tol.stroke_box_margin} (got {tol.accept})"
        )
    if not tol.accept <= tol.verify:
        raise ConfigError(
            f"config key 'tolerances.accept': must be <= tolerances.verify = {tol.verify}, so that a plan "
            f"the predictor accepted verifies (got {tol.accept})"
        )
    p = data["plant"]
    plant = Plant(
        slow=_slow_model(p["slow"], "plant.slow"),
        fast=_section(FastStage, p["fast"]),
        slow_y=_slow_model(p["slow_y"], "plant.slow_y") if "slow_y" in p else None,
    )
    noise = (("simulation.noise.velocity", c["simulation"].noise.velocity), ("robust.noise_velocity", c["robust"].noise_velocity))
    _check_velocity_noise(plant, noise)
    patterns = {
        name: PatternSpec(name, spec["family"], MappingProxyType(validate_params(name, spec)))
        for name, spec in data["patterns"].items()
    }
    extensions = c["extensions"]
    for i, module in enumerate(extensions.controller_modules):
        _import_controller_module(module, f"extensions.controller_modules.{i}")
    controllers = {name: _controller(name, spec) for name, spec in data["controllers"].items()}
    select = Selection(
        patterns=_selection(data["select"]["patterns"], patterns, "select.patterns"),
        controllers=_selection(data["select"]["controllers"], controllers, "select.controllers"),
    )
    clash = sorted(set(extensions.runs) & set(controllers))
    if clash:
        raise ConfigError(f"config key 'extensions.runs': {clash[0]!r} is also a configured controller; names must differ")
    _one_of(c["default_pattern"], patterns, "default_pattern")
    _one_of(c["study"].pattern, patterns, "study.pattern")
    _one_of(c["study"].controller, controllers, "study.controller")
    _one_of(c["default_controller"], controllers, "default_controller")
    from .sweeps import from_spec  # sweeps know their own form

    sweeps = {
        name: from_spec(
            name,
            spec,
            _selection(spec["patterns"], patterns, f"sweeps.{name}.patterns"),
            _selection(spec["controllers"], controllers, f"sweeps.{name}.controllers"),
        )
        for name, spec in data.get("sweeps", {}).items()
    }
    return Config(
        **c,
        plant=plant,
        patterns=MappingProxyType(patterns),
        controllers=MappingProxyType(controllers),
        select=select,
        sweeps=MappingProxyType(sweeps),
    )


def _check_velocity_noise(plant: Plant, values) -> None:
    """A velocity measurement error needs a velocity state: the second-order servo's (y, dy/dt); another model's
    state is y and coordinates without physical meaning (dualstage.plant.state_noise)."""
    if all(isinstance(plant.slow_axis(a), SlowStage) for a in (0, 1)):
        return
    for key, value in values:
        if value != 0.0:
            raise ConfigError(
                f"config key '{key}': must be 0 with a slow-stage model other than second_order (its state has no "
                f"velocity; the position error is simulated on its first state) (got {value})"
            )


def _slow_model(spec: Mapping[str, Any], key: str) -> SlowModel:
    """The checked slow-stage model at ``key``; what was reduced or normalised is logged."""
    from .realization import DEFAULT_FORM, realise

    form = str(spec.get("model", DEFAULT_FORM))
    r = realise(spec, key)
    if form == DEFAULT_FORM:
        return _section(SlowStage, spec)
    for note in r.notes:
        log.warning(note)
    matrix = lambda m: tuple(tuple(float(v) for v in row) for row in m)  # noqa: E731
    return LTIStage(form, matrix(r.A), matrix(r.B), matrix(r.C), matrix(r.D), json.dumps(spec, sort_keys=True), r.notes)


def _selection(value: Any, names: Mapping[str, Any], key: str) -> tuple[str, ...]:
    if value == "all":
        return tuple(names)
    unknown = [v for v in value if v not in names]
    if unknown:
        raise ConfigError(
            f"config key '{key}': unknown name {unknown[0]!r} (configured: {', '.join(names)}{did_you_mean(unknown[0], names)})"
        )
    return tuple(value)


def _import_controller_module(path: str, key: str) -> None:
    """Import a user's controller file once, so that its @register runs."""
    import importlib.util
    import sys

    file = Path(path).resolve()
    if not file.is_file():
        raise ConfigError(f"config key '{key}': no such Python file {path!r}")
    name = f"dualstage_user_{file.stem}_{hashlib.sha1(str(file).encode()).hexdigest()[:8]}"
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        del sys.modules[name]
        raise ConfigError(f"config key '{key}': importing {path!r} failed ({type(err).__name__}: {err})") from None


def _controller(name: str, spec: Mapping[str, Any]) -> ControllerSpec:
    from .controllers import params_from  # controllers know their own parameters

    def error(key: str, problem: str) -> ConfigError:
        where = f"controllers.{name}" + (f".{key}" if key else "")
        return ConfigError(f"config key '{where}': {problem}")

    given = {k: v for k, v in spec.items() if k != "kind"}
    return ControllerSpec(name, str(spec["kind"]), params_from(str(spec["kind"]), given, error))
