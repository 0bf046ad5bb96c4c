"""The file names of a run directory and of a record, and where records are kept: every other
module of ``runs`` names these files through this one."""
from __future__ import annotations

from pathlib import Path

ARGV = "argv.json"
"""The run's command line as given; what ``--resume`` re-resolves."""
CONFIG = "config.json"
"""Every resolved setting of the run (:meth:`runs.launch.settings.RunSettings.config`)."""
CODE_JSON = "code.json"
"""The code that ran it: ``commit`` and ``dirty`` of its start and, under ``resumed``,
``after_trial``, ``commit`` and ``dirty`` of each ``--resume``."""
TRIALS = "trials.csv"
"""One row per finished trial (:data:`runs.rundir.trials.TRIAL_COLUMNS`), the file rewritten as each trial ends."""
CHECKPOINT = "checkpoint.pt"
"""Saved after every trial; what ``--resume`` continues from."""
LEARNING_CURVE = "learning_curve.png"
"""Return and best-so-far return per trial (:func:`runs.rundir.trials.plot_learning_curve`)."""
COMPARE_ARGV = "compare_argv.json"
"""A run's command line as ``runs.compare`` (or the sweep) built it, in its directory; what
reuse matches on."""
RUN_JSON = "run.json"
"""A record's own file (:class:`runs.record.RunMeta`): the commit, the date, the machine,
the trials run; beside the record's copies of :data:`CONFIG`, :data:`TRIALS` and
:data:`LEARNING_CURVE`."""
RECORDS = Path("docs") / "results"
"""Where records are kept, relative to the checkout; not code, so a record does not make it dirty."""
