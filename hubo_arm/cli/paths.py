"""Every path option of a subcommand, declared once as an input or an output.

Each subcommand module declares ``PATHS = Paths(inputs=..., outputs=..., values=...)`` and
calls ``declare(parser, PATHS)`` in its ``register``. Before the subcommand runs,
``guard(args)`` checks them all together, whatever role a file plays (data, parameters,
trajectory, robot URDF, drive gains, column map, obstacles, a run folder):

- an output is a regular file or a new name (never a folder, a device node, a pipe or an
  empty name), and no two outputs are one file;
- no output is an input of the same command (the same file, through a link, or another
  spelling), its derived files (``traj.png`` beside ``traj.json``, the truth sidecar)
  included; no input lies in an output folder under a name the stage writes there;
- no output is in a run folder another process is writing (``identification.io.lock``);
  output folders are locked while the command runs, so two writers of one folder cannot
  both succeed.

``Input.kind`` says how an option's value names files: ``file``; ``data`` (``--data``:
``a.csv+b.csv@T0:T1``, the truth sidecars read beside the logs too); ``robot`` (a URDF path,
or a robot's name whose URDF is an input all the same); ``file-or-value`` (``--drive-gains
1,2,3`` or a JSON file; ``--columns`` inline or a JSON file); ``run`` (``view --run``: a
control.npz or a folder holding one). Options that take text but no path are listed in
``values``; ``tests/test_cli_paths.py`` fails for a text option of any subcommand that is in
none of the three, so a new option cannot skip the check.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

KINDS = ("file", "data", "robot", "file-or-value", "run")


@dataclass(frozen=True)
class Input:
    """A path option read by the command: its ``dest`` and how its value names files."""

    option: str
    kind: str = "file"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown input kind '{self.kind}' (known: {', '.join(KINDS)})")


@dataclass(frozen=True)
class Output:
    """A path option written by the command: a file (``suffixes`` allowed, ``also``: the
    files written beside it, from its path) or a ``folder`` (``writes``: glob patterns of
    what is written inside, ``<sub>/**`` for a whole subfolder; it is locked while the
    command runs). ``default``: the path used when the option is not given (None: no
    output)."""

    option: str
    suffixes: tuple[str, ...] | None = None
    also: Callable[[Path, argparse.Namespace], list[Path]] | None = None
    folder: bool = False
    writes: tuple[str, ...] | Callable[[], tuple[str, ...]] = ()
    default: Callable[[argparse.Namespace], str | os.PathLike | None] | None = None

    def patterns(self) -> tuple[str, ...]:
        return tuple(self.writes() if callable(self.writes) else self.writes)


@dataclass(frozen=True)
class Paths:
    """The path options of one subcommand (see the module)."""

    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    values: tuple[str, ...] = ()  # options taking text that names no file

    def options(self) -> set[str]:
        return ({i.option for i in self.inputs} | {o.option for o in self.outputs}
                | set(self.values))


def declare(parser: argparse.ArgumentParser, paths: Paths) -> None:
    """Attach ``paths`` to the subcommand's parser; ValueError (a programming error) for a
    declared option the parser does not have."""
    dests = {action.dest for action in parser._actions}
    unknown = sorted(paths.options() - dests)
    if unknown:
        raise ValueError(f"{parser.prog}: declared path option '{unknown[0]}' is not an option")
    parser.set_defaults(_paths=paths)


def text_options(parser: argparse.ArgumentParser) -> list[str]:
    """The dests of the options that take free text (no type, no choices): each must be
    an input, an output or a value of the subcommand's ``Paths``."""
    out = []
    for action in parser._actions:
        if action.nargs == 0 or action.choices is not None or action.dest in ("help",):
            continue
        if action.type not in (None, str):
            continue
        out.append(action.dest)
    return out


# ----------------------------------------------------------------------------- resolving


def _values(args: argparse.Namespace, option: str) -> list[str]:
    value = getattr(args, option, None)
    if value is None:
        return []
    items = value if isinstance(value, (list, tuple)) else [value]
    return [os.fspath(v) for v in items if v is not None]


def _robot_files(text: str) -> list[Path]:
    """The URDF of ``--robot``: the path, or the file of a known robot's name."""
    from hubo_arm.robot import HUBO_URDF, KNOWN_ROBOTS, example_robot_data_dir

    if text == "hubo_arm":
        return [HUBO_URDF]
    if text in KNOWN_ROBOTS:
        try:
            return [example_robot_data_dir() / KNOWN_ROBOTS[text].urdf]
        except ValueError:
            return []
    return [Path(text)]


def _data_files(text: str) -> list[Path]:
    """The files of ``--data`` (``a.csv+b.csv@T0:T1``) and the truth sidecars beside them."""
    from identification.logs.log_import import parse_data_spec

    try:
        spec = parse_data_spec(text)
    except ValueError:
        return [Path(text)]  # the stage says what is wrong with it
    files = list(spec.paths)
    return files + [p.with_name(p.name + ".truth.json") for p in files]


def _run_files(text: str) -> list[Path]:
    """What ``view --run`` reads: the control.npz found there and the summaries."""
    root = Path(text)
    if root.is_file():
        return [root, root.parent / "summary.json"]
    out = []
    for folder in (root, root / "control", root / "control" / "identified"):
        out += [folder / "control.npz", folder / "summary.json"]
    return out


def input_files(paths: Paths, args: argparse.Namespace) -> list[Path]:
    """Every file the command reads, from its options (as given, not resolved)."""
    files: list[Path] = []
    for entry in paths.inputs:
        for text in _values(args, entry.option):
            if entry.kind == "file":
                files.append(Path(text))
            elif entry.kind == "data":
                files += _data_files(text)
            elif entry.kind == "robot":
                files += _robot_files(text)
            elif entry.kind == "file-or-value":
                if text.strip().lower().endswith(".json") or Path(text).is_file():
                    files.append(Path(text))
            else:  # run
                files += _run_files(text)
    return files


@dataclass
class Targets:
    """The outputs of one command: files (with their allowed suffixes) and folders (with
    what is written inside)."""

    files: dict[Path, tuple[str, ...] | None] = field(default_factory=dict)
    folders: dict[Path, tuple[str, ...]] = field(default_factory=dict)
    options: dict[Path, str] = field(default_factory=dict)  # path -> its option


def output_targets(paths: Paths, args: argparse.Namespace) -> Targets:
    """The files and folders the command writes (the defaults of options not given too)."""
    from hubo_arm.errors import HuboArmError

    out = Targets()
    for entry in paths.outputs:
        value = getattr(args, entry.option, None)
        if value is None and entry.default is not None:
            value = entry.default(args)
        if value is None:
            continue
        flag = "--" + entry.option.replace("_", "-")
        if not os.fspath(value).strip():
            raise HuboArmError(f"{flag}: an empty path; give a "
                               f"{'folder' if entry.folder else 'file name'}", value=value)
        path = Path(value)
        if entry.folder:
            out.folders[path] = entry.patterns()
            out.options[path] = flag
            continue
        out.files[path] = entry.suffixes
        out.options[path] = flag
        for extra in entry.also(path, args) if entry.also is not None else []:
            out.files[Path(extra)] = None
            out.options[Path(extra)] = f"{flag} (written beside it)"
    return out


def check(paths: Paths, args: argparse.Namespace) -> Targets:
    """Check every output of the command against every input (see the module)."""
    from identification.io.lock import check_unlocked
    from identification.io.provenance import check_output_folder, check_outputs

    inputs = input_files(paths, args)
    targets = output_targets(paths, args)
    check_outputs(targets.files, inputs)
    folders = list(targets.folders)
    for folder, patterns in targets.folders.items():
        check_output_folder(folder, patterns, inputs)
    for target in [*targets.files, *folders]:
        check_unlocked(target)
    return targets


@contextlib.contextmanager
def guard(args: argparse.Namespace) -> Iterator[None]:
    """Check the command's paths, then run the block holding its output folders' locks."""
    from identification.io.lock import FolderLock

    paths: Paths | None = getattr(args, "_paths", None)
    if paths is None:
        yield
        return
    targets = check(paths, args)
    with contextlib.ExitStack() as stack:
        for folder in targets.folders:
            stack.enter_context(FolderLock(folder))
        yield


def beside(suffix: str) -> Callable[[Path, argparse.Namespace], list[Path]]:
    """``also`` for a file written beside the output with ``suffix`` added to its name
    (``d.csv`` -> ``d.csv.truth.json``)."""
    return lambda path, _args: [path.with_name(path.name + suffix)]


def with_suffix(suffix: str, unless: str | None = None
                ) -> Callable[[Path, argparse.Namespace], list[Path]]:
    """``also`` for a file of the output's stem with another suffix (``traj.png``), left out
    when the flag ``unless`` (a dest) is set."""
    def also(path: Path, args: argparse.Namespace) -> list[Path]:
        if unless is not None and getattr(args, unless, False):
            return []
        return [path.with_suffix(suffix)] if path.suffix else []

    return also

