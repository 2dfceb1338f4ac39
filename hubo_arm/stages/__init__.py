"""One library call per pipeline stage: each reads the files of the stage before and writes its own.

The CLI subcommands in ``hubo_arm.cli`` are thin wrappers around these.
"""
