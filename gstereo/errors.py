"""The one exception type users see, and the exit codes of the ``gstereo`` command.

Exit codes (what scripts and SLURM can rely on): :data:`EXIT_OK` everything asked for was done;
:data:`EXIT_FAILED` the command ran but some runs or trainings failed (its summary names them);
:data:`EXIT_USAGE` bad input or usage (one ``error: ...`` line on stderr); :data:`EXIT_INTERRUPTED`
interrupted (Ctrl-C / SIGINT), finished work is saved.
"""

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class GStereoError(Exception):
    """A user-facing error (bad input, missing file, unknown name). Message is one line."""
