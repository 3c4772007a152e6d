"""The one small interface every controller implements, and the registry of controller kinds.

A controller sees what a real slow-stage controller sees at t_k -- the state
estimate of both axes and the number of points machined so far, plus the
pattern and its minimal-motion reference given once at :meth:`Controller.reset`
-- and returns the command to hold on [t_k, t_k+1). It never simulates the
plant or machines points: :mod:`dualstage.simulate` does both, the same way for
every controller.

A new controller is one module in this package that defines a subclass with
a ``kind`` and a frozen ``Params`` dataclass, plus one entry under
``controllers`` in the configuration (``kind`` and parameters); one that
searches its parameters before the run overrides :meth:`Controller.tune`. Modules here
are discovered automatically. Keep heavy imports (solvers) inside methods:
the configuration is validated by importing these modules.
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Hashable, Iterable, Mapping

import numpy as np

STATUS_OPTIMAL = "optimal"
STATUS_FALLBACK = "fallback"  # the previous plan shifted by one block was applied
STATUS_LATE = "fallback_timeout"  # ... because the solve missed its deadline
STATUS_UNVERIFIED = "fallback_unverified"  # ... and it could not be verified either (model mismatch)
STATUS_OPEN_LOOP = "open_loop"  # a controller without an admissibility check (e.g. frequency split)


@dataclass(frozen=True)
class Problem:
    """What a controller is given once, before the run."""

    points: np.ndarray  # targets c_j, shape (J, 2), machining order
    reference: np.ndarray  # minimal-motion reference c-hat_j, shape (J, 2)
    x0: np.ndarray  # initial slow-stage state, shape (2, n): one row per axis, position first (plant.padded)


@dataclass(frozen=True)
class Observation:
    """What a controller sees at t_k."""

    k: int
    t: float
    x: np.ndarray  # slow-stage state estimate, shape (2, n), position first; axis a's own order, zero after
    j: int  # points machined before t_k


@dataclass(frozen=True)
class Decision:
    """What a controller returns at t_k."""

    command: np.ndarray  # slow-stage position command of both axes, held on [t_k, t_k+1)
    status: str
    predicted: np.ndarray | None = None  # predicted positions at t_k, t_k+1, ... shape (2, L)
    planned: np.ndarray | None = None  # predicted machined counts j(k|k), j(k+1|k), ...: the points planned per T_s interval
    ticks: np.ndarray | None = None  # the T_f ticks (1..M) of [t_k, t_k+1) at which its planned points are machined (None: 1, 2, ...)


class Controller(abc.ABC):
    """A slow-stage controller. Subclasses set ``kind`` and ``Params`` and implement two methods."""

    kind: ClassVar[str]
    Params: ClassVar[type]
    enforces_constraints: ClassVar[bool] = False  # True: guarantees Y and the stroke (contract tests hold it to that)

    def __init__(self, name: str, params: Any, cfg, resources: "Resources"):
        self.name = name
        self.params = params
        self.cfg = cfg
        self.resources = resources

    @classmethod
    def horizons(cls, cfg, params) -> tuple[int, ...]:
        """The horizons nbar whose admissible sets this controller uses (the workflow builds them)."""
        return ()

    def tune(self, problem: Problem) -> dict[str, Any] | None:
        """A pre-run search of this controller's own parameters on ``problem`` (closed-loop trials), or nothing.

        :func:`dualstage.experiment.run` calls it once, before :meth:`reset`. A controller that
        searches (the frequency split's rate) settles its parameters here and returns the search's
        record, written to run.json as ``tuning``: ``parameter``, ``value``, ``completes``,
        ``history`` (one entry per trial). The default searches nothing and returns None.
        """
        return None

    @abc.abstractmethod
    def reset(self, problem: Problem) -> None:
        """Prepare for a run of ``problem``."""

    @abc.abstractmethod
    def step(self, obs: Observation) -> Decision:
        """The command for [t_k, t_k+1)."""


class Resources:
    """Shared, cached inputs a controller may ask for: the admissible set of an axis and a horizon nbar, and
    whatever a controller derives from the configuration alone (:meth:`cached`).

    ``set_files`` are artifacts written by ``dualstage sets``; each is checked
    against the configuration (a stale or foreign artifact is refused) and
    serves its own nbar, for every axis whose model it was built for (both,
    when the axes share a model). A set without a file is computed in process.
    """

    def __init__(self, cfg, set_files: Iterable[str] = ()):
        from .. import sets

        self.cfg = cfg
        self._sets: dict[tuple[int, int], Any] = {}
        self._built: dict[Hashable, Any] = {}
        for path in set_files:
            aset = sets.load(path)
            axes = [a for a in sets.set_axes(cfg) if aset.signature == sets.params_signature(sets.set_params(cfg, aset.nbar, a))]
            if not axes:  # refuse a stale or foreign one, saying what differs (from the x axis's)
                sets.check_params(aset.params, sets.set_params(cfg, aset.nbar, 0), path)
            for a in axes:
                self._sets[(a, aset.nbar)] = aset
                sets.adopt_margins(cfg, aset, a)  # the index predictor's hysteresis need not recompute them

    def admissible_set(self, nbar: int, axis: int = 0):
        from .. import sets

        key = (axis if axis in sets.set_axes(self.cfg) else 0, nbar)  # axes with one model share one set
        if key not in self._sets:
            self._sets[key] = self.compute(nbar, key[0])
        return self._sets[key]

    def cached(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """``build()``, made once for every controller of these resources that asks by ``key``.

        For what depends only on the configuration and the controller's parameters (a condensed model,
        its rows made irredundant): the offline planner's warm-start runs and a study's runs of one
        machine then share one build instead of repeating it (on the resonant example, tens of seconds).
        """
        if key not in self._built:
            self._built[key] = build()
        return self._built[key]

    def compute(self, nbar: int, axis: int):
        """A set no artifact was given for (a subclass may fetch it from elsewhere, e.g. a cache)."""
        from .. import sets

        return sets.admissible_set(self.cfg, nbar, axis)


REGISTRY: dict[str, type[Controller]] = {}


def register(cls: type[Controller]) -> type[Controller]:
    """Class decorator: make a controller kind available by name."""
    if not dataclasses.is_dataclass(getattr(cls, "Params", None)):
        raise TypeError(f"{cls.__name__} needs a dataclass Params")
    if cls.kind in REGISTRY and REGISTRY[cls.kind] is not cls:
        raise ValueError(f"controller kind {cls.kind!r} registered twice")
    REGISTRY[cls.kind] = cls
    return cls


def params_from(kind: str, given: Mapping[str, Any], error: Callable[[str, str], Exception]):
    """Build the Params of ``kind`` from a mapping; ``error(key, problem)`` makes the exception to raise."""
    cls = REGISTRY.get(kind)
    if cls is None:
        from ..errors import did_you_mean

        raise error("kind", f"unknown controller kind {kind!r} (registered: {', '.join(sorted(REGISTRY))}){did_you_mean(kind, REGISTRY)}")
    allowed = {f.name for f in dataclasses.fields(cls.Params)}
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise error(unknown[0], f"unknown parameter for kind {kind} (allowed: {', '.join(sorted(allowed)) or 'none'})")
    try:
        return cls.Params(**given)
    except TypeError as err:
        raise error("", str(err)) from None
    except ValueError as err:  # "<key>: <problem>"
        key, _, problem = str(err).partition(": ")
        raise error(key, problem) from None
