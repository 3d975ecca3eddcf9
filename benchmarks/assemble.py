"""Assemble BENCHMARKS.md from the result files the benchmark scripts write.

Each script in benchmarks/ writes its own section to benchmarks/results/<name>.md with the
machine, the date and medians measured side by side in one run; this joins them in order.
Run: python benchmarks/assemble.py
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ["landing", "landing_instructions", "pin", "recording", "doe", "native_rollout", "native_settings", "native_batch",
         "montecarlo", "montecarlo_scale", "montecarlo_memory", "cluster_paper", "surrogate", "fit", "amga", "asa", "reproduce", "robust_stage"]
HEADER = """# Benchmarks

Speed targets are shown here, never asserted in tests. Every section comes from a script in
`benchmarks/` (named in it) and gives the machine, the date and the load; numbers are medians of
runs measured side by side in one process or one run, because the machine is shared and noisy.
Regenerate a section by running its script, then `python benchmarks/assemble.py`.
"""


def main() -> None:
    results = ROOT / "benchmarks" / "results"
    files = {p.stem: p for p in results.glob("*.md")}
    names = [n for n in ORDER if n in files] + sorted(set(files) - set(ORDER))
    parts = [HEADER] + [files[n].read_text().strip() + "\n" for n in names]
    (ROOT / "BENCHMARKS.md").write_text("\n".join(parts))
    print(f"BENCHMARKS.md: {', '.join(names)}")


if __name__ == "__main__":
    main()
