"""A screenshot of the real rerun viewer showing a recording, on a virtual screen (no display needed).

    python scripts/viewer_screenshot.py results/recordings/compare.rrd docs/images/viewer.png --half

Starts Xvfb on a free display, runs the viewer that rerun-sdk ships (`rerun`, beside this Python)
with Mesa's software Vulkan driver, lets it save a screenshot and quit, and stops Xvfb whatever
happens. Needs the Debian packages xvfb and mesa-vulkan-drivers (.ci/run installs them). About
35 s on 2 cores. Exit 0 and a PNG at the output path, or a one-line error.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

WINDOW = "1600x1000"  # the viewer renders at twice this (its scale factor on Xvfb)
TIMEOUT_S = 240


def viewer() -> str:
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else (shutil.which("rerun") or "rerun")


def missing() -> list[str]:
    """What is not installed for a headless screenshot (empty when all is there)."""
    need = {"Xvfb": shutil.which("Xvfb"), "Mesa's Vulkan driver (mesa-vulkan-drivers)": _lavapipe()}
    return [name for name, found in need.items() if not found]


def _lavapipe() -> bool:
    icd = Path("/usr/share/vulkan/icd.d")
    return icd.is_dir() and any("lvp" in p.name for p in icd.iterdir())


def _free_display() -> int:
    for n in range(99, 199):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display between :99 and :198")


def screenshot(recording: Path, out: Path, window: str = WINDOW) -> Path:
    """Run the viewer on ``recording`` under Xvfb and save its screenshot to ``out``."""
    display = _free_display()
    width, height = window.split("x")
    xvfb = subprocess.Popen(["Xvfb", f":{display}", "-screen", "0", f"{width}x{height}x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        for _ in range(100):  # until the X socket is there
            if Path(f"/tmp/.X11-unix/X{display}").exists():
                break
            time.sleep(0.05)
        out.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "DISPLAY": f":{display}", "WGPU_BACKEND": "vulkan"}
        r = subprocess.run([viewer(), str(recording), "--window-size", window, "--screenshot-to", str(out)],
                           env=env, capture_output=True, text=True, timeout=TIMEOUT_S)  # fmt: skip
        if r.returncode != 0 or not out.exists():
            last = (r.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"the viewer exited {r.returncode} without a screenshot ({last})")
        return out
    finally:
        xvfb.terminate()
        try:
            xvfb.wait(timeout=10)
        except subprocess.TimeoutExpired:
            xvfb.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--window-size", default=WINDOW)
    ap.add_argument("--half", action="store_true", help="save at half the viewer's size (the window size: smaller file)")
    args = ap.parse_args()
    if not args.recording.is_file():
        print(f"viewer_screenshot: {args.recording}: no such recording", file=sys.stderr)
        return 2
    if missing():
        print(f"viewer_screenshot: not installed: {', '.join(missing())} (apt-get install xvfb mesa-vulkan-drivers)", file=sys.stderr)
        return 2
    try:
        t0 = time.perf_counter()
        screenshot(args.recording, args.out, args.window_size)
        if args.half:
            from PIL import Image

            image = Image.open(args.out)
            image.resize((image.width // 2, image.height // 2), Image.LANCZOS).save(args.out, optimize=True)
    except (RuntimeError, subprocess.TimeoutExpired) as err:
        print(f"viewer_screenshot: {err}", file=sys.stderr)
        return 1
    print(f"{args.out}: screenshot of {args.recording} in the rerun viewer ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
