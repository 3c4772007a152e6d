"""Slow-stage controllers: the interface (:mod:`.base`) and every module of this package, registered by kind."""

from __future__ import annotations

import importlib
import pkgutil

from .base import REGISTRY, Controller, Decision, Observation, Problem, Resources, params_from, register

for _module in pkgutil.iter_modules(__path__):
    if _module.name != "base":
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["REGISTRY", "Controller", "Decision", "Observation", "Problem", "Resources", "params_from", "register", "make"]


def make(name: str, kind: str, params, cfg, resources: Resources) -> Controller:
    """Instantiate the controller ``name`` of ``kind`` with validated ``params``."""
    return REGISTRY[kind](name, params, cfg, resources)
