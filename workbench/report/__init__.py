"""HTML and PDF validation report built from run directories, experiment curves and metrics."""

from .build import ReportResult, build_report

__all__ = ["build_report", "ReportResult"]
