"""Where a file came from: SHA-256 of input files, and a record a stage writes into its
outputs so that a later stage (or the report) can tell files that no longer belong together."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from identification.errors import InputError
from identification.io.atomic import output_target


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 hex digest of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def input_record(path: str | os.PathLike) -> dict[str, str]:
    """``{"path": <as given>, "sha256": <digest>}`` of one input file."""
    return {"path": str(path), "sha256": file_sha256(path)}


def inputs_record(paths: Iterable[str | os.PathLike | None]) -> list[dict[str, str]]:
    """The records of the given input files (None entries skipped)."""
    return [input_record(p) for p in paths if p is not None]


def stale_inputs(record: Any, base: str | os.PathLike | None = None) -> list[str]:
    """The inputs of a stage file's ``inputs`` record that changed or vanished since it was
    written; [] when all match. A path is tried as recorded, then its tails below ``base``
    (the run folder), so a moved folder or another working directory still matches."""
    if not isinstance(record, list):
        return []
    stale = []
    for entry in record:
        if not isinstance(entry, dict) or "path" not in entry or "sha256" not in entry:
            continue
        path = Path(str(entry["path"]))
        candidates = [path]
        if base is not None:  # a folder moved, or read from another working directory:
            # the recorded path's tail below ``base`` (runs/q/measure/x.csv -> measure/x.csv)
            parts = path.parts[1:] if path.is_absolute() else path.parts
            candidates += [Path(base).joinpath(*parts[k:]) for k in range(len(parts))]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None or file_sha256(found) != entry["sha256"]:
            stale.append(str(entry["path"]))
    return stale


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def same_path(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when ``a`` and ``b`` name one file: the same resolved path (also when neither
    exists yet), or the same file through links."""
    a, b = Path(a), Path(b)
    try:
        if a.resolve() == b.resolve():
            return True
    except (OSError, RuntimeError):  # a link loop: compare what exists
        pass
    return _same_file(a, b)


def check_outputs(
    outputs: dict[str | os.PathLike, tuple[str, ...] | None],
    inputs: Iterable[str | os.PathLike | None],
) -> None:
    """InputError when an output would replace an input of the same command (same file, also
    through links or another spelling of the path), is not a regular file (a folder, a device
    node, an empty name: ``atomic.output_target``), is named twice, or has a suffix that does
    not fit what is written. ``outputs`` maps each output path to its allowed suffixes
    (None: any)."""
    given = [Path(p) for p in inputs if p is not None]
    seen: list[Path] = []
    for out, suffixes in outputs.items():
        out_path = output_target(out)
        for source in given:
            if same_path(out_path, source):
                raise InputError(f"{out_path}: the output would overwrite the input {source}; "
                                 "give another output name", file=str(out_path))
        for other in seen:
            if same_path(out_path, other):
                raise InputError(f"{out_path}: named for two outputs ({other})",
                                 file=str(out_path))
        seen.append(out_path)
        if suffixes and out_path.suffix.lower() not in suffixes:
            raise InputError(f"{out_path}: this output is written as {suffixes[0]}; give a name "
                             f"ending in {' or '.join(suffixes)}", file=str(out_path))


def check_output_folder(
    folder: str | os.PathLike,
    writes: Iterable[str],
    inputs: Iterable[str | os.PathLike | None],
) -> None:
    """InputError when ``folder`` (an output folder, made if missing) exists and is not a
    folder, or when an input lies inside it under a name the stage writes there (``writes``:
    glob patterns relative to the folder, e.g. ``control.npz``, ``*.png``, ``excite/**``)."""
    text = os.fspath(folder)
    if not str(text).strip():
        raise InputError("an empty output folder name", file=str(text))
    root = Path(text)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: exists and is not a folder (an output folder is made "
                         "if missing)", file=str(root))
    patterns = list(writes)
    try:
        base = root.resolve()
    except (OSError, RuntimeError):
        return
    for source in (Path(p) for p in inputs if p is not None):
        try:
            inside = source.resolve().relative_to(base)
        except (ValueError, OSError, RuntimeError):
            continue
        if any(_written(inside, pattern) for pattern in patterns):
            raise InputError(f"{source}: this input is inside the output folder {root}, where "
                             f"the stage writes {inside}; give another output folder",
                             file=str(source))


def _written(relative: Path, pattern: str) -> bool:
    """True when the file ``relative`` (to the output folder) is one ``pattern`` names: a
    glob of the same depth (``*.png``, ``control/summary.json``), or ``<folder>/**`` (``**``)
    for everything below a folder."""
    if pattern == "**":
        return True
    if pattern.endswith("/**"):
        prefix = Path(pattern[:-3]).parts
        return relative.parts[:len(prefix)] == prefix and len(relative.parts) > len(prefix)
    return len(relative.parts) == len(Path(pattern).parts) and relative.match(pattern)
