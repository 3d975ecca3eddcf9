"""The study layer: the paper's method on a study directory, from the baseline to the report.

Its modules, each importing only those above it in this list (tests/test_architecture.py holds
the order, docs/architecture.md draws it):

    results     the typed result of every step, the settings, the file names, the paper's changes
    directory   StudyDir: the files, the digests, the config that made the DOE, the step cache
    steps       the paper's steps (baseline, CO, all-at-once, verification, comparison, optimize)
    fit         the surrogates of a DOE, fitted and validated (fit.json)
    robust      the robust stage (RobustStage: search, acceptance, estimate)
    report      DIR/report.md and the figures of a study's steps (drawn after the steps return)
    pipeline    `rlv reproduce`: every step in order, its figures, reproduce.json and report.md

Import what you use from its module (``from rlv_mujoco.study.pipeline import reproduce``); this
package imports nothing itself.
"""
