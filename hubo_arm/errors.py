"""The one error type the CLI turns into a one-line message and exit code 2."""


class HuboArmError(ValueError):
    """Bad input or a failed stage; the message names the file, column, joint or value."""
