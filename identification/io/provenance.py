"""Where a file came from: SHA-256 of input files, and a record a stage writes into its
outputs so that a later stage (or the report) can tell files that no longer belong together."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from identification.errors import InputError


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


def check_outputs(
    outputs: dict[str | os.PathLike, tuple[str, ...] | None],
    inputs: Iterable[str | os.PathLike | None],
) -> None:
    """ValueError when an output would replace an input of the same command (same file, also
    through links or another spelling of the path), is an existing folder, or has a suffix
    that does not fit what is written. ``outputs`` maps each output path to its allowed
    suffixes (None: any)."""
    given = [Path(p) for p in inputs if p is not None]
    for out, suffixes in outputs.items():
        out_path = Path(out)
        if out_path.is_dir():
            raise InputError(f"{out_path}: is a folder, not a file name", file=str(out_path))
        for source in given:
            if out_path.resolve() == source.resolve() or _same_file(out_path, source):
                raise InputError(f"{out_path}: the output would overwrite the input {source}; "
                                 "give another output name", file=str(out_path))
        if suffixes and out_path.suffix.lower() not in suffixes:
            raise InputError(f"{out_path}: this output is written as {suffixes[0]}; give a name "
                             f"ending in {' or '.join(suffixes)}", file=str(out_path))
