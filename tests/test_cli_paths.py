"""Every path option is declared, and one writer holds a run folder (hubo_arm.cli.paths,
identification.io.lock)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap

import pytest

from hubo_arm.cli import build_parser
from hubo_arm.cli.paths import text_options
from identification.io.lock import LOCK_NAME, FolderLock, check_unlocked


def subcommands() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions
                  if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_text_option_is_an_input_an_output_or_a_value(name):
    parser = subcommands()[name]
    paths = parser.get_default("_paths")
    assert paths is not None, f"{name} declares no PATHS"
    undeclared = sorted(set(text_options(parser)) - paths.options())
    assert not undeclared, f"{name}: text options in none of inputs, outputs, values: {undeclared}"


def test_a_folder_held_by_another_live_process_is_refused_then_cleared(tmp_path):
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from identification.io.lock import FolderLock
            with FolderLock({str(folder)!r}):
                print("held", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match=f"being written by PID {holder.pid}"):
            check_unlocked(folder / "params.json")
        with pytest.raises(ValueError, match=f"PID {holder.pid}"), FolderLock(folder):
            pass
    finally:
        holder.kill()
        holder.wait()
    (folder / LOCK_NAME).write_text(f"{holder.pid}\n")  # as a killed holder may leave it
    check_unlocked(folder / "params.json")  # no live holder: free
    with FolderLock(folder):
        assert (folder / LOCK_NAME).read_text().split("\n")[0] == str(os.getpid())
    assert folder.is_dir() and not (folder / LOCK_NAME).exists()
