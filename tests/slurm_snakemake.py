"""``python -m snakemake`` for the Slurm tests, with the Slurm executor plugin's status
polling capped at :data:`CAP` seconds.

While no job finishes, snakemake-executor-plugin-slurm (2.8) adds 10 s to its polling
interval after every status check, up to 180 s (hard-coded). Real clusters want that;
on the tests' one-node cluster, whose jobs take seconds, it made most of the two tests'
time (about 8 of their 13 minutes were spent waiting for the next check). Everything
else is the plugin's own code: submission, status queries, cancellation, retries.
"""

import sys

from snakemake_executor_plugin_slurm import Executor

CAP = 3.0


def _get(self):
    value = self._next_seconds_between_status_checks
    return self.workflow.remote_execution_settings.seconds_between_status_checks if value is None else value


def _set(self, value):
    self._next_seconds_between_status_checks = None if value is None else min(float(value), CAP)


Executor.next_seconds_between_status_checks = property(_get, _set)

if __name__ == "__main__":
    from snakemake.cli import main

    sys.exit(main())
