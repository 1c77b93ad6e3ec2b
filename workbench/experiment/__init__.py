"""Experiment curves with provenance, registers of repeated experiments, and the plot digitiser.

- :mod:`workbench.experiment.source`: the source-folder format (``source.toml`` + CSV curves [+ peaks
  file]), :func:`load_experiment`, :func:`experiment_for_case`.
- :mod:`workbench.experiment.register`: impact registers (``kind = "register"``), the peaks of each
  impact over many repetitions of one experiment.
- :mod:`workbench.experiment.digitise`: ``workbench digitise IMAGE ...`` (axis calibration, extraction
  of one curve by colour or from manual pixel points, CSV + source.toml stub + overlay PNG).

The impact-peak detector lives in :mod:`workbench.compare.peaks` (it serves simulated series too).
Users' guide: docs/experiment.md.
"""

from .source import (
    ExperimentCurve,
    ExperimentSource,
    compare_stored_peaks,
    detect_source_peaks,
    experiment_for_case,
    load_experiment,
)

__all__ = [
    "ExperimentCurve",
    "ExperimentSource",
    "compare_stored_peaks",
    "detect_source_peaks",
    "experiment_for_case",
    "load_experiment",
]
