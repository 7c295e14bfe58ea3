"""Parametric trade studies and Monte Carlo yield.

Public API
----------
``plan_study(spec, n_grid=41) -> Plan`` validates ``spec.study`` (format: :mod:`rcc_opt.study.plan`)
and lists the points, warm-start chains and chunks; ``run_study(spec_or_path, out, *, workers,
scheduler, resume, n_grid, progress, formats, client) -> StudyResult`` runs it (executors, files
and table columns: :mod:`rcc_opt.study.run`); ``estimate_yield(spec, *, samples, seed, support)
-> YieldResult`` is the Monte Carlo yield (:mod:`rcc_opt.study.mc`).
"""
from .mc import YieldResult, estimate_yield, wilson
from .plan import Plan, plan_study
from .run import StudyResult, run_study, study_table

__all__ = ["plan_study", "Plan", "run_study", "StudyResult", "study_table", "estimate_yield",
           "YieldResult", "wilson"]
