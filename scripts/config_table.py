"""Write config/README.md: a table of every key of config/config.yaml (default, unit, paper, meaning).

    python scripts/config_table.py            # rewrite config/README.md
    python scripts/config_table.py --check    # exit 1 if config/README.md is out of date

Read from the configuration file's own layout and comments (each key's comment names its unit in
brackets and the paper's section or equation), so the table says what the file says.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "config.yaml"
OUT = ROOT / "config" / "README.md"
UNIT = re.compile(r"\[([^\],]{1,12})\]")
PAPER = re.compile(r"((?:Sec\.|Secs\.) [IVX]+(?:-[A-Z](?:\.\d)?)?(?:, [IVX]+(?:-[A-Z](?:\.\d)?)?)*|eqs?\. \(?[\dA-Za-z]+\)?(?:[-,] ?\(?\d+[a-z]?\)?)*|ref\. \[\d+\])")
HEADER = """# Configuration keys

Every key of [`config.yaml`](config.yaml), its default, unit and the place in the paper (Kalabic,
Goldsmith & Di Cairano, ACC 2017) it comes from; "ours" marks a choice the paper does not make (the
comment says why). Generated from the file's comments by `python scripts/config_table.py`; a test
checks that it is current. Override a value with `snakemake --config 'stroke={delta: 0.02}'` or
`dualstage ... --set stroke.delta=0.02`, or a whole file with `--configfile my.yaml` / `--config my.yaml`.

| key | default | unit | paper | meaning |
|---|---|---|---|---|
"""


def rows(text: str):
    """(dotted key, default, comment) for every key, comments continued on the lines below joined."""
    stack: list[tuple[int, str]] = []
    out: list[list[str]] = []
    for line in text.splitlines():
        body, _, comment = line.partition("#")
        if not body.strip():
            if comment and out and line.index("#") > 0:  # a continued comment of the key above
                out[-1][2] += " " + comment.strip()
            continue
        indent = len(body) - len(body.lstrip())
        key, _, value = body.strip().partition(":")
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, key.strip()))
        out.append([".".join(k for _, k in stack), value.strip(), comment.strip()])
    return out


def table(text: str) -> str:
    lines = []
    for key, default, comment in rows(text):
        units = [u for u in UNIT.findall(comment) if not u.startswith(("p_", "v_", "a_"))]
        paper = "; ".join(PAPER.findall(comment)) or ("ours" if "our" in comment.lower() else "")
        shown = f"`{default}`" if default else "(section)"
        meaning = comment.replace("|", "\\|")
        lines.append(f"| `{key}` | {shown} | {units[-1] if units else ''} | {paper} | {meaning} |")
    return HEADER + "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="exit 1 if config/README.md is out of date")
    args = ap.parse_args()
    text = table(CONFIG.read_text())
    if args.check:
        current = OUT.read_text() if OUT.exists() else ""
        if current != text:
            print(f"{OUT} is out of date: run python scripts/config_table.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"{OUT}: {text.count(chr(10)) - HEADER.count(chr(10))} keys")
    return 0


if __name__ == "__main__":
    sys.exit(main())
