"""Atomic output: a result appears complete or not at all; tables that carry their units."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: str | Path) -> None:
    """InputError if ``path`` could not be created, without creating anything (checked before the work)."""
    path = Path(path).absolute()
    ancestor = path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"{path.parent}: cannot create output folder ({ancestor} is not a folder)")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise InputError(f"{path.parent}: cannot create output folder ({ancestor} is not writable)")


def writable_parent(path: str | Path) -> Path:
    """Create the folder of ``path`` if needed; InputError if it cannot be written."""
    path = Path(path)
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"{parent}: cannot create output folder ({err.strerror})") from None
    if not os.access(parent, os.W_OK):
        raise InputError(f"{parent}: output folder is not writable")
    return parent


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place only if the block succeeds."""
    path = Path(path)
    parent = writable_parent(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; give it the usual mode
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; it replaces ``path`` only if the block succeeds."""
    path = Path(path)
    parent = writable_parent(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def write_table(table, out_dir: str | Path, stem: str, markdown: str) -> list[Path]:
    """``stem``.csv (full precision) and ``stem``.md beside it, each written atomically."""
    out_dir = Path(out_dir)
    csv, md = out_dir / f"{stem}.csv", out_dir / f"{stem}.md"
    with atomic_file(csv) as tmp:
        table.to_csv(tmp, index=False, float_format="%.9g")
    with atomic_file(md) as tmp:
        tmp.write_text(markdown + "\n")
    return [csv, md]


def write_parquet(table, path: str | Path, units: dict[str, str]) -> None:
    """``table`` as Parquet with each column's unit in the schema: field metadata ``unit`` and a
    table-level ``units`` JSON map (read back with ``pyarrow.parquet.read_schema``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = pa.Table.from_pandas(table, preserve_index=False)
    fields = [f.with_metadata({"unit": units[f.name]}) if f.name in units else f for f in data.schema]
    known = {name: units[name] for name in data.column_names if name in units}
    meta = {**(data.schema.metadata or {}), b"units": json.dumps(known).encode()}
    pq.write_table(data.cast(pa.schema(fields, metadata=meta)), path)
