"""Capture the progress bars of `rlv reproduce --quick` as a terminal shows them (issue 23).

Runs the command in a detached tmux session (a real terminal, so rich draws its bars), captures
the pane every few seconds while it runs, and writes the capture with the most phases drawn to
docs/img/progress_reproduce_quick.txt (text: what the terminal showed at that moment).

    python scripts/progress_capture.py [--out /tmp/rlv-progress] [--every 5]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/tmp/rlv-progress", help="study directory (removed first)")
    parser.add_argument("--every", type=float, default=5.0, help="seconds between captures")
    parser.add_argument("--target", default=str(ROOT / "docs" / "img" / "progress_reproduce_quick.txt"))
    args = parser.parse_args()
    if shutil.which("tmux") is None:
        sys.exit("tmux is not installed")
    shutil.rmtree(args.out, ignore_errors=True)
    session = "rlv-progress"
    subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
    command = (f"cd {ROOT} && RERUN=off MPLBACKEND=Agg {Path(sys.executable).parent / 'rlv'} reproduce "
               f"configs/reference.toml --quick --out {args.out}; echo RLV-DONE; sleep 600")
    subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "120", "-y", "40", command], check=True)
    best, best_count = "", -1
    try:
        while True:
            time.sleep(args.every)
            pane = subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True,
                                  text=True).stdout
            lines = [line.rstrip() for line in pane.splitlines()]
            count = sum("ETA" in line for line in lines)
            unfinished = any("ETA" in line and "0:00:00" not in line for line in lines)
            if count >= best_count and (unfinished or count > best_count):
                best, best_count = "\n".join(lines).strip() + "\n", count
            if any("RLV-DONE" in line for line in lines):
                break
    finally:
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
    Path(args.target).write_text(
        f"# `rlv reproduce configs/reference.toml --quick` in a 120-column terminal (tmux capture, "
        f"{time.strftime('%Y-%m-%d')})\n\n" + best)
    print(f"{args.target}: {best_count} bars")


if __name__ == "__main__":
    main()
