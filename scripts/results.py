"""docs/results.md: the measured results, generated from the committed studies' JSON.

    python scripts/results.py            # writes docs/results.md
    python scripts/results.py --check    # exit status 1 when docs/results.md is not what this writes
    python scripts/results.py -          # prints it

Every measured result the prose of the repository quotes lives in docs/results.md (speeds live in
BENCHMARKS.md, nowhere else); README.md and the docs point here. The sources are the studies'
robust.json (`rlv reproduce CONFIG --out DIR` writes DIR/robust/robust.json; the committed copies
are docs/reproduction/robust.json and docs/reproduction/pin4/robust.json): rerun a study, copy its
robust.json over the committed one and run this again. tests/test_results.py fails when the
committed page is stale. Values are shown in the display units of the response registry
(rlv_mujoco/responses.py), as every table of the tool shows them; no wall time is shown here.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the checkout's package, when run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from rlv_mujoco.responses import response  # noqa: E402  (display units: one convention)

PAGE = ROOT / "docs" / "results.md"
COMMAND = "python scripts/results.py"
#: (name, config, directory of the committed study)
STUDIES = (
    ("fixed orifice", "configs/reference.toml", "docs/reproduction"),
    ("4-point pin", "configs/pin4.toml", "docs/reproduction/pin4"),
)
DESIGNS = ("baseline", "start", "final")  # robust.json's designs, in the order shown
GEOMETRY = (("alpha_deg", "dead-point angle alpha", "deg", 3), ("l_max", "pillar length deployed L_max", "m", 4),
            ("l_min", "pillar length at dead point L_min", "m", 4), ("l_stow", "pillar length stowed L_stow", "m", 4),
            ("sleeve_length", "sleeve length L_sl", "m", 4), ("retracted_length", "retracted length L_ret", "m", 4),
            ("margin", "length margin e", "m", 4))
LANDING = ("a_max", "f_max", "s_max", "c_min", "tilt_max_deg", "outcome", "energy_error", "eta")
#: the headline quantities: (key, label, condition or None for the geometry, response name)
CHANGES = (("a_max", "a_max, cond1", "cond1", "a_max"), ("f_max", "f_max, cond1", "cond1", "f_max"),
           ("L_max", "L_max", None, "l_max"), ("e", "length margin e", None, "margin"))


def paper_changes() -> dict[str, float]:
    """The paper's Table 12 changes (AMGA, two conditions), as the study reports them."""
    for module in ("rlv_mujoco.study.results", "rlv_mujoco.reproduce"):
        try:
            found = getattr(importlib.import_module(module), "PAPER_CHANGES", None)
        except ImportError:
            continue
        if found is not None:
            return dict(found)
    raise SystemExit("scripts/results.py: PAPER_CHANGES (the paper's Table 12) not found in rlv_mujoco")


def _value(design: dict, condition: str | None, name: str) -> float | None:
    source = design.get("geometry", {}) if condition is None else design.get("landings", {}).get(condition, {})
    value = source.get(name)
    return None if value is None else float(value)


def _change(value: float | None, base: float | None) -> str:
    return "-" if value is None or not base else f"{100.0 * (value - base) / abs(base):+.2f} %"


def _pct(p: float, digits: int = 2) -> str:
    return f"{100 * p:.{digits}f} %"


def _shown(name: str, value) -> str:
    """A landing response in its display unit, without the unit."""
    return response(name).display(value)


def _failures(mc: dict) -> str:
    return f"{mc['failures']} / {mc['samples']} ({mc['seed']})"


def _bound(percent: float) -> str:
    """Two decimals, or one significant digit below 0.01 (0.006)."""
    return f"{percent:.2f}" if percent >= 0.01 else f"{percent:.1g}"


def _interval(mc: dict) -> str:
    return f"{_pct(mc['p_fail'])} ({_bound(100 * mc['p_fail_low'])}-{_bound(100 * mc['p_fail_high'])} %)"


def _estimate(design: dict) -> str:
    est = design.get("estimate") or {}
    if est.get("p_fail") is None:
        return "-"
    return f"{100 * est['p_fail']:.3g} % ({est['cov']:.2f}, {est['landings']})"


def _modes(mc: dict) -> str:
    modes = {k: v for k, v in mc.get("modes", {}).items() if v}
    return ", ".join(f"{k} {v}" for k, v in modes.items()) or "none"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def load(root: Path = ROOT) -> list[tuple[str, str, str, dict]]:
    studies = []
    for name, config, directory in STUDIES:
        path = root / directory / "robust.json"
        studies.append((name, config, f"{directory}/robust.json", json.loads(path.read_text())))
    return studies


def render(root: Path = ROOT) -> str:
    studies = load(root)
    paper = paper_changes()
    out = [
        "# Results",
        "",
        f"<!-- Generated by `{COMMAND}` from the committed studies' JSON. Do not edit by hand:",
        "     rerun a study, copy its robust.json here and regenerate (tests/test_results.py fails",
        "     when this page is stale). -->",
        "",
        "The measured results of the committed studies, each number in one place: README.md and the",
        "docs point here, and speeds are in BENCHMARKS.md. SI inputs; tables in the display units of",
        "every table of the tool (docs/guide.md, \"Units\"). The studies:",
        "",
    ]
    for name, config, source, data in studies:
        out.append(f"- {name}: `rlv reproduce {config}` (config digest {data['inputs']['config']}, "
                   f"code {data['code_version']}): {source}, report {source.rsplit('/', 1)[0]}/report.md.")
    target = studies[0][3]["target"]
    out += ["", f"Dispersed landings are judged against `failure_probability_max` = {_pct(target)} (the target).", ""]

    # --- the headline
    out += ["## The headline: changes against the baseline", "",
            "Real landings of each design against its study's baseline (cond1 for a_max and f_max; L_max and e "
            "from the kinematics). The paper's optimum and the two-condition optima meet the requirements in "
            "cond1 and cond2 only; the robust optima across the touchdown dispersion, accepted by fresh "
            "dispersed landings.", ""]
    columns = [("paper (AMGA, two conditions)", None, None)]
    for name, _, _, data in studies:
        columns += [(f"two-condition AMGA optimum, {name}", data, "start"), (f"robust optimum, {name}", data, "final")]
    rows = []
    for key, label, condition, name in CHANGES:
        row = [label, f"{paper[key]:+.2f} %"]
        for _, data, which in columns[1:]:
            row.append(_change(_value(data[which], condition, name), _value(data["baseline"], condition, name)))
        rows.append(row)
    row = ["failures / dispersed landings (seed): share", "-"]
    for _, data, which in columns[1:]:
        mc = data[which]["montecarlo"]
        row.append(f"{_failures(mc)}: {_pct(mc['p_fail'])}")
    rows.append(row)
    out += _table(["change against the baseline", *(c[0] for c in columns)], rows) + [""]

    # --- across the dispersion
    out += ["## Across the touchdown dispersion", "",
            "The baseline and the two-condition optimum on the dispersed landings of the search's seed; the "
            "robust optimum on fresh ones it never saw (its acceptance). P(fail) with its Clopper-Pearson 95 % "
            "interval and one-sided 95 % upper bound; the subset-simulation estimate with its coefficient of "
            "variation and the landings it took (docs/robust.md).", ""]
    rows = []
    for name, _, _, data in studies:
        for which in DESIGNS:
            design = data[which]
            mc = design["montecarlo"]
            verdict = "meets the target" if mc["meets_target"] else "does not meet the target"
            rows.append([name, design["label"], _failures(mc), _interval(mc), f"{100 * mc['p_fail_upper']:.3f} %",
                         verdict, _estimate(design), _modes(mc)])
    out += _table(["design space", "design", "failures / landings (seed)", "P(fail), 95 % CI",
                   "one-sided bound", "verdict", "P(fail) by subset simulation (c.o.v., landings)",
                   "failures per mode"], rows) + [""]

    # --- the designs' real landings
    out += ["## The designs in their real landings", "",
            "cond1 and cond2 of each config, changes against the baseline in parentheses.", ""]
    rows = []
    for name, _, _, data in studies:
        base = data["baseline"]
        for which in DESIGNS:
            d = data[which]

            def shown(condition, key, geometry_digits=None):
                value = _value(d, condition, key)
                if geometry_digits is not None:
                    text = f"{value:.{geometry_digits}f}"
                else:
                    text = _shown(key, value)
                return text if which == "baseline" else f"{text} ({_change(value, _value(base, condition, key))})"

            rows.append([name, d["label"], shown("cond1", "a_max"), shown("cond1", "f_max"), shown(None, "l_max", 4),
                         shown(None, "margin", 4),
                         f"{_shown('s_max', _value(d, 'cond1', 's_max'))} / {_shown('s_max', _value(d, 'cond2', 's_max'))}",
                         shown("cond2", "c_min"), f"{_value(d, None, 'alpha_deg'):.2f}"])
    out += _table(["design space", "design", f"a_max cond1 ({response('a_max').display_unit})",
                   f"f_max cond1 ({response('f_max').display_unit})", "L_max (m)", "e (m)",
                   f"s_max cond1 / cond2 ({response('s_max').display_unit})",
                   f"c_min cond2 ({response('c_min').display_unit})", "alpha (deg)"], rows) + [""]

    # --- the robust search and its acceptance
    out += ["## The robust search and its acceptance", "",
            "Each search (on real landings over common dispersed touchdowns, docs/robust.md) from its "
            "start, the search it ran, the design probability it aimed at, and where it ended; then each "
            "acceptance on fresh landings.", ""]
    rows = []
    for name, _, _, data in studies:
        method = "COBYLA" if data["settings"]["search"].get("method", "cobyla") == "cobyla" else "CMA-ES"
        for search in data["searches"]:
            ev = search["evaluation"]
            rows.append([name, search["start"], method, _pct(search["p_design"], 3), f"{ev['a_max']:.2f}",
                         f"{ev['l_max']:.4f}", str(search["landings"]), search["stop"]])
    out += _table(["design space", "search from", "search", "design probability", "a_max cond1 (m/s²)", "L_max (m)",
                   "landings", "stop"], rows) + [""]
    rows = []
    for name, _, _, data in studies:
        for number, attempt in enumerate(data["attempts"], 1):
            acc = attempt["acceptance"]
            rows.append([name, str(number), attempt["start"], f"{attempt['evaluation']['a_max']:.2f}",
                         _failures(acc), _interval(acc), f"{100 * acc['p_fail_upper']:.3f} %",
                         "accepted" if acc["meets_target"] else "refused"])
    out += _table(["design space", "attempt", "searched from", "a_max cond1 (m/s²)", "failures / fresh landings (seed)",
                   "P(fail), 95 % CI", "one-sided bound", "verdict"], rows) + [""]
    rows = [[name, str(sum(data["landings"].values())), ", ".join(f"{k} {v}" for k, v in data["landings"].items()),
             data["stop"]] for name, _, _, data in studies]
    out += _table(["design space", "landings of the robust stage", "by step", "stage's end"], rows) + [""]

    # --- the baseline
    name, config, _, data = studies[0]
    base = data["baseline"]
    out += ["## The baseline vehicle", "",
            f"`rlv geometry {config}` and `rlv simulate {config} -c COND` of the baseline design "
            f"(the same in both studies), from {studies[0][2]}.", ""]
    out += _table(["quantity", "value"], [[label, f"{base['geometry'][key]:.{digits}f} {unit}"]
                                         for key, label, unit, digits in GEOMETRY]) + [""]
    rows = []
    for key in LANDING:
        entry = response(key)
        row = [f"{entry.label} {key}" + (f" ({entry.display_unit})" if entry.display_unit else "")]
        for condition in ("cond1", "cond2"):
            landing = base["landings"][condition]
            text = _shown(key, landing.get(key))
            if entry.time and landing.get(entry.time) is not None:
                text += f" at {landing[entry.time]:.3f} s"
            row.append(text)
        rows.append(row)
    for leg in range(len(base["landings"]["cond1"]["legs"])):
        row = [f"leg {leg}: f_max / s_max ({response('f_max').display_unit} / {response('s_max').display_unit})"]
        for condition in ("cond1", "cond2"):
            peaks = base["landings"][condition]["legs"][leg]
            row.append(f"{_shown('f_max', peaks['f_max'])} / {_shown('s_max', peaks['s_max'])}")
        rows.append(row)
    out += _table(["response", "cond1", "cond2"], rows) + [""]
    return "\n".join(out)


def main(argv: list[str]) -> int:
    text = render()
    if argv == ["-"]:
        sys.stdout.write(text)
        return 0
    if argv == ["--check"]:
        if PAGE.is_file() and PAGE.read_text() == text:
            return 0
        print(f"docs/results.md is stale: run `{COMMAND}` and commit it", file=sys.stderr)
        return 1
    if argv:
        print(f"usage: {COMMAND} [--check | -]", file=sys.stderr)
        return 2
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
