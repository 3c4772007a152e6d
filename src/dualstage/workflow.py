"""Glue between the Snakemake workflow and the package.

The Snakefile validates its ``config`` with :func:`load`, writes the effective
configuration once to a file the ``dualstage`` CLI reads, and gives every rule
a signature of just the configuration sections it depends on (as a Snakemake
``params``), so that a rule reruns exactly when one of its inputs changes.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from functools import cache
from pathlib import Path
from typing import Any, Mapping

import yaml

from .config import Config, load_config, value_at


def load(snakemake_config: Mapping[str, Any]) -> Config:
    """Validate Snakemake's ``config`` (after ``--config`` and ``--configfile``).

    ``snakemake --config 'stroke={delta: 0.02}'`` reaches a nested value, but
    Snakemake parses nested values as plain strings; they are read back as
    YAML scalars here, so that ``'0.02'`` is the number it was meant to be.
    """
    return load_config(_unmixed(_scalars(snakemake_config)))


def _unmixed(config: Mapping[str, Any]) -> Mapping[str, Any]:
    """Snakemake merges ``--configfile`` over config/config.yaml key by key, so a ``plant.slow`` that names another
    model still carries the default's second-order keys; they are dropped where they are the default's values (a
    file of the package's own merge replaces the model: ``config._switches_model``)."""
    slow = config.get("plant", {}).get("slow", {})
    if slow.get("model", "second_order") == "second_order":
        return config
    default = load_config().to_dict()["plant"]["slow"]
    kept = {k: v for k, v in slow.items() if not (k in default and k != "model" and default[k] == v and k not in _form_keys(slow["model"]))}
    return {**config, "plant": {**config["plant"], "slow": kept}}


def _form_keys(form: str) -> tuple[str, ...]:
    from .realization import FORMS

    return FORMS.get(form, ())


def _scalars(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _scalars(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_scalars(v) for v in value]
    if isinstance(value, str):
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return value
        return parsed if isinstance(parsed, (int, float, bool)) else value
    return value


def write_effective_config(cfg: Config, path: str | Path) -> str:
    """Write the validated configuration to ``path`` if its content changed; return the path."""
    path = Path(path)
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return str(path)


@cache
def code_signature() -> str:
    """A hash of the package's source: results are recomputed when the code that made them changes."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def signature(cfg: Config, *keys: str) -> str:
    """A short hash of the configuration values under the dotted ``keys`` and of the package's code."""
    data = cfg.to_dict()
    picked = {"code": code_signature()}
    for key in keys:
        picked[key] = value_at(data, key, default=KeyError)
        if picked[key] is KeyError:  # a mistyped key would silently hash as absent
            raise KeyError(f"signature: no config key {key!r}")
    return hashlib.sha256(json.dumps(picked, sort_keys=True).encode()).hexdigest()[:16]


def console_script() -> str:
    """The ``dualstage`` command of the environment Snakemake runs in (not whatever is first on PATH)."""
    beside = Path(sys.executable).with_name("dualstage")
    if beside.exists():
        return str(beside)
    found = shutil.which("dualstage")
    return found if found else f"{sys.executable} -m dualstage"


def horizons(cfg: Config, controller: str) -> tuple[int, ...]:
    """The horizons nbar whose admissible sets a configured controller needs."""
    from .controllers import REGISTRY

    spec = cfg.controllers[controller]
    return tuple(REGISTRY[spec.kind].horizons(cfg, spec.params))


def set_file(cfg: Config, nbar: int, axis: int = 0) -> str:
    """The artifact of the admissible set of horizon nbar for an axis: one shared file when the axes share a model,
    ``nbar{n}_x.npz`` and ``nbar{n}_y.npz`` when they differ (each built once, from its own model)."""
    from .plant import axis_models

    x, y = axis_models(cfg)
    return f"results/sets/nbar{nbar}.npz" if x == y else f"results/sets/nbar{nbar}_{'xy'[axis]}.npz"


def set_files(cfg: Config, controller: str) -> list[str]:
    """The set artifacts a configured controller needs: per horizon, one shared file or one per axis."""
    return sorted({set_file(cfg, n, a) for n in horizons(cfg, controller) for a in (0, 1)})
