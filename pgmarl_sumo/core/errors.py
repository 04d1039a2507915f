"""The one exception type for bad user input, and its warning.

The CLI turns an :class:`InputError` into a one-line message and exit code 2;
its message names the input (file, field, scenario index) that is wrong. An
:class:`InputWarning` becomes one ``warning:`` line and the command goes on.
The readers that raise them are in :mod:`pgmarl_sumo.core.validation`.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown id, an impossible request."""


class InputWarning(UserWarning):
    """Input that runs but deserves a line on stderr: a closure outside the simulated time, an input
    file changed since the run a manifest records. The CLI prints it as one line."""
