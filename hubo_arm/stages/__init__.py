"""One library call per pipeline stage: each reads the files of the stage before and writes its own.

Each ``run_<stage>`` reads as its steps (read, check, compute, write), takes its settings
dataclass (checked when made; the defaults are the pipeline's, ``ideal()`` the paper's
setting) plus keyword changes, and returns its typed result (``hubo_arm.results``), whose
``to_json()`` the stage file is written from. ``log_reading`` holds what identify, validate
and payload share: ``LogSettings`` and the log reader. The CLI subcommands in
``hubo_arm.cli`` are thin wrappers around these.
"""
