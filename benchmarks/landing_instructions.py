"""Instructions a step of the 1 s cond1 landing against bare stepping, by valgrind's callgrind:
where the landing's extra cost over MuJoCo's own stepping goes (a count, so the machine's load does
not move it). Optionally beside an earlier revision.

Run: python benchmarks/landing_instructions.py [--against REV]   (needs valgrind; about 2 min a tree)
Writes benchmarks/results/landing_instructions.md (then python benchmarks/assemble.py).

Collected inside mj_step only (--toggle-collect=mj_step): for the landing, simulate(cfg, "cond1",
record=False), whose mj_step calls run the compiled laws as callbacks; for bare stepping, the
same model from the same initial state, 5000 steps with no callbacks. Inclusive counts per step.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = """
import sys, mujoco
from rlv_mujoco.config import load_config
from rlv_mujoco.landing import simulate, initial_state
from rlv_mujoco.vehicle import build
cfg = load_config(sys.argv[2])
if sys.argv[1] == "bare":
    cond = cfg.condition("cond1"); vm = build(cfg, cond); data = initial_state(vm, cfg, cond)
    mujoco.mj_step(vm.model, data, nstep=5000)
else:
    simulate(cfg, "cond1", record=False)
"""
# what is counted, by the function names callgrind_annotate prints (inclusive)
PARTS = [("mj_step, all of it", r"\?\?\?:mj_step \["),
         ("the compiled laws (rlv_control, with their pow and tanh calls)", r"laws\.c:rlv_control \["),
         ("  of which libm's pow", r"pow@@?GLIBC_2\.(?:29|2\.5) \["),
         ("  of which libm's tanh", r"s_tanh\.c:tanh \["),
         ("MuJoCo applying the ground forces (mj_applyFT)", r"\?\?\?:mj_applyFT \["),
         ("MuJoCo's actuation (mj_fwdActuation)", r"\?\?\?:mj_fwdActuation \[")]


def count(tree: Path, mode: str) -> dict[str, int]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1"}
        # run in the tree: python -c puts the working directory first on sys.path
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", "--toggle-collect=mj_step",
                        sys.executable, "-c", SCRIPT, mode, str(ROOT / "configs" / "reference.toml")],
                       env=env, cwd=tree, check=True, capture_output=True)
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True, capture_output=True,
                              text=True).stdout
    got = {}
    for label, pattern in PARTS:
        values = [int(m.group(1).replace(",", "")) for line in text.splitlines()
                  if re.search(pattern, line) and (m := re.match(r"\s*([\d,]+)", line))]
        got[label] = max(values, default=0)
    return got


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--against", default=None)
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not installed")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from landing_speed import _build_revision

    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    trees = {f"this tree ({head})": ROOT}
    with tempfile.TemporaryDirectory() as tmp:
        if args.against:
            trees = {args.against: _build_revision(args.against, Path(tmp)), **trees}
        counts = {name: (count(tree, "bare"), count(tree, "landing")) for name, tree in trees.items()}
    steps = 5000
    lines = ["## Instructions a step, landing against bare stepping (benchmarks/landing_instructions.py)", "",
             f"valgrind's callgrind, collected inside mj_step; reference cond1, 5000 steps of 2e-4 s, compiled laws, "
             f"record=False; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Thousands of instructions a step "
             "(inclusive) in the landing and in bare stepping (the same model, no callbacks), and the landing's "
             "extra as a share of bare stepping's whole mj_step.", "",
             "| part | " + " | ".join(f"{n}: landing | bare | extra" for n in trees) + " |",
             "| --- | " + " | ".join("---: | ---: | ---:" for _ in trees) + " |"]
    for label, _ in PARTS:
        cells = []
        for name in trees:
            bare, landing = counts[name][0][label], counts[name][1][label]
            whole = counts[name][0][PARTS[0][0]]
            cells.append(f"{landing / steps / 1e3:.2f} k | {bare / steps / 1e3:.2f} k | {(landing - bare) / whole:+.3f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    (ROOT / "benchmarks" / "results" / "landing_instructions.md").write_text(text)


if __name__ == "__main__":
    main()
