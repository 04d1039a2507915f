"""The one exception type for bad user input.

The CLI turns an :class:`InputError` into a one-line message and exit code 2;
its message names the input (file, field, scenario index) that is wrong. The
readers that raise it are in :mod:`pgmarl_sumo.core.validation`.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown id, an impossible request."""
