"""The one exception type for bad user input, its warning, and readers that raise it.

The CLI turns an :class:`InputError` into a one-line message and exit code 2;
its message names the input (file, field, scenario index) that is wrong. An
:class:`InputWarning` becomes one ``warning:`` line and the command goes on.
"""

import xml.etree.ElementTree as ET
from pathlib import Path


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown id, an impossible request."""


class InputWarning(UserWarning):
    """Input that runs but deserves a line on stderr: a closure outside the simulated time, an input
    file changed since the run a manifest records. The CLI prints it as one line."""


def read_xml(path: Path) -> ET.Element:
    """The root of an XML file; :class:`InputError` names the file if it is missing or malformed."""
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"{path}: malformed XML ({exc})") from None
