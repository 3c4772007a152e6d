"""One colour per controller, the same in every figure and recording, whichever others are shown.

The built-in controllers and the README's example baselines have fixed colours
(matplotlib's tab20, which reads well on white and on rerun's dark
background; a variant takes the lighter partner of its controller's colour); any other name gets one from the rest of the palette, chosen by a
stable hash of the name, so adding a controller never recolours another.
"""

from __future__ import annotations

import hashlib

# matplotlib's tab20: tab10's colours, each with a lighter partner for a variant of the same controller
TAB20 = (
    "#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#d62728", "#ff9896", "#9467bd", "#c5b0d5",
    "#8c564b", "#c49c94", "#e377c2", "#f7b6d2", "#7f7f7f", "#c7c7c7", "#bcbd22", "#dbdb8d", "#17becf", "#9edae5",
)  # fmt: skip
FIXED = {
    "ecg": TAB20[0],  # blue; the paper's ECG
    "ecg_eq21_interval_end": TAB20[1],  # light blue: the same ECG, the other reading of eq. (21)
    "freqsplit": TAB20[2],  # orange
    "freqsplit_tuned": TAB20[3],  # light orange
    "freqsplit_fastest": TAB20[4],  # green
    "mpc": TAB20[6],  # red
    "next_point": TAB20[8],  # purple (the README's example baselines)
    "hold": TAB20[10],  # brown
    "ecg_track": TAB20[12],  # pink
    "ecg_track_eq21_machined_by": TAB20[13],  # light pink
    "offline": TAB20[18],  # cyan
}
GREYS = ("#7f7f7f", "#c7c7c7")  # grey is for the pattern
SPARE = tuple(c for c in TAB20 if c not in FIXED.values() and c not in GREYS)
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
