"""The stability pair of docs/robust.md: a study's robust search again, its inputs moved by 1e-9.

    python scripts/robust_stability.py DIR OUT [--workers K] [--factor 1e-9]

DIR is a finished study (`rlv reproduce CONFIG --out DIR`) whose DIR/robust/search_baseline.json
is the stage's search from the config's own design. This runs the same search (the stored
inputs: the stage's settings, design probability, baseline values and trade-off) on the study's
config with vehicle.mass and damper.v0 scaled by 1 + factor, from the start design with every
variable scaled by 1 + factor, its landings memoised in OUT/search.sqlite (an interrupted run
replays them), its result in OUT/search.json, and prints both searches side by side: each
round's a_max, the final a_max and design, their relative differences, and each run's tie_gap
(the certificate: a change that moves every compared value by less than half of it changes no
choice). Exit status 1 when the final a_max differ by more than 1 %.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from rlv_mujoco.compiled_laws import load_compiled_laws  # noqa: E402
from rlv_mujoco.config import with_overrides  # noqa: E402
from rlv_mujoco.execution import Executor  # noqa: E402
from rlv_mujoco.numeric import jsonable  # noqa: E402
from rlv_mujoco.robust import land_conditions, land_designs  # noqa: E402
from rlv_mujoco.robust.search import SearchResult, SearchSettings, robust_search  # noqa: E402
from rlv_mujoco.study.directory import StudyDir  # noqa: E402
from rlv_mujoco.study.robust import held_tradeoff  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--factor", type=float, default=1e-9)
    args = parser.parse_args(argv)
    step_file = args.study / "robust" / "search_baseline.json"
    stored = json.loads(step_file.read_text())
    inputs, original = stored["inputs"], SearchResult.from_dict(stored["result"])
    study = StudyDir(args.study)
    cfg = study.config()
    scale = 1.0 + args.factor
    moved = with_overrides(cfg, {"vehicle.mass": cfg.vehicle.mass * scale, "damper.v0": cfg.damper.v0 * scale})
    start = {k: float(v) * scale for k, v in inputs["start"].items()}
    settings = SearchSettings(**inputs["settings"])
    tradeoff = held_tradeoff(cfg)
    args.out.mkdir(parents=True, exist_ok=True)
    with Executor(args.workers, None, load_compiled_laws) as run:
        result = robust_search(moved, start, inputs["baseline"], float(inputs["p"]),
                               land=lambda c, conditions: land_conditions(c, conditions, executor=run),
                               land_many=lambda requests: land_designs(requests, executor=run),
                               settings=settings, tradeoff=tradeoff, memo=args.out / "search.sqlite",
                               log=print)
    (args.out / "search.json").write_text(json.dumps(jsonable(result.to_dict()), indent=1))
    print("| | the study's search | inputs x (1 + %g) |" % args.factor)
    print("| --- | --- | --- |")
    for a, b in zip(original.rounds, result.rounds):
        print(f"| round {a.round} a_max (m/s^2) | {a.best.a_max:.6f} | {b.best.a_max:.6f} |")
    print(f"| rounds, designs, landings | {len(original.rounds)}, "
          f"{sum(r.evaluations for r in original.rounds)}, {original.landings} | "
          f"{len(result.rounds)}, {sum(r.evaluations for r in result.rounds)}, {result.landings} |")
    print(f"| tie_gap | {original.tie_gap:.3g} | {result.tie_gap:.3g} |")
    if original.evaluation is None or result.evaluation is None:
        print("one of the searches found no design")
        return 1
    a, b = original.evaluation.a_max, result.evaluation.a_max
    spread = max(abs(result.design[k] - v) / abs(v) for k, v in original.design.items() if v)
    print(f"| final a_max (m/s^2) | {a:.6f} | {b:.6f} |")
    print(f"final a_max {abs(b - a) / a:.3g} apart (relative); every design variable within {spread:.3g}")
    return 0 if abs(b - a) <= 0.01 * a else 1


if __name__ == "__main__":
    sys.exit(main())
