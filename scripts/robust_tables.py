"""The robust stage's results as markdown rows, from a study's robust.json (docs/robust.md).

    python scripts/robust_tables.py docs/reproduction/robust.json docs/reproduction/pin4/robust.json
"""

import json
import sys

from rlv_mujoco.study.results import RobustStudy
from rlv_mujoco.study.robust import comparison_rows


def pct(value):
    return "-" if value is None else f"{value:+.2f} %"


def main(paths):
    header = ("| design space | design | failures / landings (seed) | P(fail) 95 % CI | one-sided bound | "
              "P(fail) by subset simulation (c.o.v., landings) | a_max cond1 | f_max cond1 | L_max | e | "
              "s_max cond1 / cond2 | c_min cond2 | alpha |")
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for path in paths:
        result = RobustStudy.from_dict(json.load(open(path)))
        name = path.split("/")[-2]
        for row in comparison_rows(result):
            est = "-" if row["p_fail_estimate"] is None else (
                f"{100 * row['p_fail_estimate']:.3g} % ({row['p_fail_cov']:.2f}, {row['estimate_landings']})")
            print(f"| {name} | {row['label']} | {row['failures']} / {row['samples']} ({row['seed']}) | "
                  f"{100 * row['p_fail']:.2f} % ({100 * row['p_fail_low']:.3f}-{100 * row['p_fail_high']:.2f} %) | "
                  f"{100 * row['p_fail_upper']:.3f} % | {est} | {row['a_max']:.2f} ({pct(row['a_max_change'])}) | "
                  f"{row['f_max'] / 1e3:.1f} kN ({pct(row['f_max_change'])}) | {row['L_max']:.4f} m ({pct(row['L_max_change'])}) | "
                  f"{row['e']:.4f} m ({pct(row['e_change'])}) | {1e3 * row['s_max_cond1']:.1f} / {1e3 * row['s_max_cond2']:.1f} mm | "
                  f"{row['c_min_cond2']:.3f} m | {row['alpha_deg']:.2f} deg |")
        print(f"<!-- {name}: stage {result.wall_time:.0f} s, landings {result.landings}, stop {result.stop} -->")


if __name__ == "__main__":
    main(sys.argv[1:])
