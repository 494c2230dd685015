"""Reproducible studies: run ``studies/NAME/`` into ``results/NAME/`` with a provenance.

- :func:`start` / :class:`Recorder` (in :mod:`gfopt.study.provenance`): what a
  study or benchmark calls to write ``provenance.json`` beside its results;
- :func:`run_study`, :func:`run_all`, :func:`check`, :func:`study_names`
  (in :mod:`gfopt.study.runner`): what ``gfopt study`` calls.
"""

from gfopt.study.provenance import (
    FILE_NAME,
    LOCK_FILE,
    Recorder,
    check_environment,
    find_root,
    read_lock,
    read_provenance,
    staleness,
    start,
    summary,
)
from gfopt.study.runner import (
    Status,
    check,
    description,
    run_all,
    run_study,
    study_names,
    study_order,
    study_script,
)

__all__ = [
    "FILE_NAME",
    "LOCK_FILE",
    "Recorder",
    "check_environment",
    "Status",
    "check",
    "description",
    "find_root",
    "read_lock",
    "read_provenance",
    "run_all",
    "run_study",
    "staleness",
    "start",
    "study_names",
    "study_order",
    "study_script",
    "summary",
]
