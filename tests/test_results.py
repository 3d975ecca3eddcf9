"""docs/results.md is what scripts/results.py writes from the committed studies' JSON."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("results_script", ROOT / "scripts" / "results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_results_page_is_current():
    script = _script()
    committed = (ROOT / "docs" / "results.md").read_text()
    assert committed == script.render(), f"docs/results.md is stale: run `{script.COMMAND}` and commit it"


def test_the_check_mode_says_so():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "results.py"), "--check"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_it_reads_the_numbers_from_the_json():
    """The headline's first robust change, worked out here from robust.json by hand."""
    import json

    data = json.loads((ROOT / "docs" / "reproduction" / "robust.json").read_text())
    base, final = data["baseline"]["landings"]["cond1"]["a_max"], data["final"]["landings"]["cond1"]["a_max"]
    change = f"{100 * (final - base) / base:+.2f} %"
    headline = _script().render().split("## Across")[0]
    assert f"| {change} |" in headline
    assert f"{data['final']['montecarlo']['failures']} / {data['final']['montecarlo']['samples']}" in headline
