"""Robust design against the touchdown dispersion (docs/robust.md): the dispersion's sampler and
its u <-> x maps, binomial statistics, a landing's verdict, the real-landing Monte Carlo of one
design (stored, resumable, with sequential stopping) and the worst-case search.

    from rlv_mujoco import load_config
    from rlv_mujoco.robust import run_montecarlo, planned_looks, worst_case
    cfg = load_config("configs/reference.toml")
    mc = run_montecarlo(cfg, 2000, out_dir="runs/mc", workers=2)
    mc.p_fail, (mc.p_fail_low, mc.p_fail_high), mc.p_fail_upper, mc.meets_target, mc.modes
    wc = worst_case(cfg, store_dir="runs/mc", workers=2)
    records = land_conditions(cfg, to_physical(cfg.dispersion, u), workers=2)  # a batch, with modes
"""

from .dispersion import (DEFAULT_DURATION, TruncatedMarginal, as_conditions, marginals, sample_conditions,
                         sample_points, to_physical, to_standard, uniform_points)
from .montecarlo import (MonteCarloResult, MonteCarloStore, design_config, evaluate_landing, land_conditions, land_designs,
                         load_design, run_montecarlo, summarise, write_worst_conditions)
from .stats import (CONFIDENCE, Look, clopper_pearson, decide, lower_bound, planned_looks,
                    samples_for_no_failure, upper_bound)
from .verdict import FAILURE_MODES, REQUIREMENTS, Requirement, failure_modes, trusted
from .worstcase import WorstCase, WorstCaseResult, worst_case

__all__ = [
    "DEFAULT_DURATION", "TruncatedMarginal", "as_conditions", "marginals", "sample_conditions", "sample_points",
    "to_physical", "to_standard", "uniform_points",
    "MonteCarloResult", "MonteCarloStore", "design_config", "evaluate_landing", "land_conditions", "land_designs", "load_design",
    "run_montecarlo", "summarise", "write_worst_conditions",
    "CONFIDENCE", "Look", "clopper_pearson", "decide", "lower_bound", "planned_looks", "samples_for_no_failure",
    "upper_bound",
    "FAILURE_MODES", "REQUIREMENTS", "Requirement", "failure_modes", "trusted",
    "WorstCase", "WorstCaseResult", "worst_case",
]
