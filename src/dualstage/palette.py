"""One colour per controller, the same in every figure and recording, whichever others are shown.

The built-in controllers and the README's example baselines have fixed colours
(matplotlib's tab10, which reads well on white and on rerun's dark
background); any other name gets one from the rest of the palette, chosen by a
stable hash of the name, so adding a controller never recolours another.
"""

from __future__ import annotations

import hashlib

TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
FIXED = {
    "ecg": TAB10[0],  # blue
    "freqsplit": TAB10[1],  # orange
    "freqsplit_fastest": TAB10[2],  # green
    "mpc": TAB10[3],  # red
    "next_point": TAB10[4],  # purple
    "hold": TAB10[5],  # brown
}
SPARE = tuple(c for c in TAB10 if c not in FIXED.values() and c != "#7f7f7f")  # grey is for the pattern
PATTERN = "#9a9a9a"  # target points, in every figure and recording
REFERENCE = "#000000"  # the minimal-motion reference (figures; recordings use white on their dark background)


def colour(controller: str) -> str:
    """The hex colour of a controller's series."""
    if controller in FIXED:
        return FIXED[controller]
    index = int(hashlib.sha1(controller.encode()).hexdigest(), 16) % len(SPARE)
    return SPARE[index]


def rgb(controller: str) -> tuple[int, int, int]:
    """The same colour as 0-255 RGB (for rerun)."""
    h = colour(controller).lstrip("#")
    return tuple(int(h[i : i + 2], 16) for i in (0, 2, 4))
