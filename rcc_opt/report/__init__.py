"""Reports of a design or an evaluation: markdown with PNG figures, PDF through typst.

Public API: :func:`write_design_report`, :func:`write_evaluate_report`, :func:`report_specs`
(and :func:`design_document` / :func:`evaluate_document`, the report content as blocks, whose
figures are matplotlib Figure objects).  The report never calls a solver except through
``report_specs``, which runs ``design`` or ``evaluate`` like the CLI does.
"""
from .content import design_document, evaluate_document
from .fmt import fmt, num
from .write import report_specs, write_blocks, write_design_report, write_evaluate_report

__all__ = ["write_design_report", "write_evaluate_report", "report_specs", "design_document",
           "evaluate_document", "write_blocks", "fmt", "num"]
