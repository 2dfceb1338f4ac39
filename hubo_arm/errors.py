"""The errors the CLI turns into one line and exit code 2: ``identification.errors``'s
hierarchy, and ``HuboArmError`` for what only the robot, the stages or the pipeline know."""

from identification.errors import (  # noqa: F401 - the hierarchy, importable from here
    DataError,
    InputError,
    LimitError,
    SolverError,
    ToolkitError,
)


class HuboArmError(ToolkitError):
    """Bad input or a failed stage; the message names the file, column, joint or value."""
