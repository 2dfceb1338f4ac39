"""A table of named float columns written in blocks: CSV or NPZ by the file's suffix.

``BlockTable`` takes the rows block by block (``add``) into a private scratch folder beside
the target (a CSV's text, or one raw ``.npy`` per column), so a long table never sits in
memory; ``writer()`` then makes the file for ``atomic.OutputSet.write`` / ``atomic_write``
(the CSV moved into place, the NPZ zipped from the columns, ``numpy.load`` reads it as
``numpy.savez`` writes it). The scratch folder is removed by ``close`` (or the ``with``
block), whatever happened. CSV values are written with 17 significant digits (they read
back to the same doubles).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

SUFFIXES = (".csv", ".npz")


class BlockTable:
    """``n_rows`` rows of the float columns ``names``, added in blocks, for ``target``
    (``.csv`` or ``.npz``)."""

    def __init__(self, target: str | os.PathLike, names: Sequence[str], n_rows: int):
        self.target = Path(target)
        self.suffix = self.target.suffix.lower()
        if self.suffix not in SUFFIXES:
            raise ValueError(f"{self.target}: a table is .csv or .npz, not "
                             f"'{self.target.suffix}'")
        if len(set(names)) < len(names) or not names:
            raise ValueError(f"{self.target}: column names must be distinct and not none")
        self.names = list(names)
        self.n_rows = int(n_rows)
        self.rows = 0
        folder = self.target.parent
        folder.mkdir(parents=True, exist_ok=True)
        self.scratch = Path(tempfile.mkdtemp(prefix=f".{self.target.stem}.{os.getpid()}.",
                                             dir=folder))
        self._handles: list = []
        try:
            if self.suffix == ".csv":
                handle = open(self.scratch / "table.csv", "w", encoding="utf-8", newline="\n")
                handle.write(",".join(self.names) + "\n")
                self._handles = [handle]
            else:
                for k in range(len(self.names)):
                    handle = open(self.scratch / f"{k}.npy", "wb")
                    self._handles.append(handle)
                    np.lib.format.write_array_header_2_0(handle, {
                        "descr": np.lib.format.dtype_to_descr(np.dtype("<f8")),
                        "fortran_order": False, "shape": (self.n_rows,)})
        except BaseException:
            self.close()
            raise

    def add(self, block: np.ndarray) -> None:
        """The next rows, (n, len(names)) floats in the order of ``names``."""
        block = np.asarray(block, dtype="<f8")
        if block.ndim != 2 or block.shape[1] != len(self.names):
            raise ValueError(f"{self.target}: a block of {len(self.names)} columns expected, "
                             f"got shape {block.shape}")
        if self.rows + block.shape[0] > self.n_rows:
            raise ValueError(f"{self.target}: more than the {self.n_rows} rows announced")
        if self.suffix == ".csv":
            np.savetxt(self._handles[0], block, delimiter=",", fmt="%.17g")
        else:
            for k, handle in enumerate(self._handles):
                handle.write(np.ascontiguousarray(block[:, k]).tobytes())
        self.rows += block.shape[0]

    def writer(self) -> Callable[[Path], None]:
        """A writer of the finished table into a temporary path (``OutputSet.write``);
        ValueError if fewer rows than announced were added."""
        if self.rows != self.n_rows:
            raise ValueError(f"{self.target}: {self.rows} rows added, {self.n_rows} announced")

        def write(tmp: Path) -> None:
            for handle in self._handles:
                handle.close()
            if self.suffix == ".csv":
                os.replace(self.scratch / "table.csv", tmp)
                return
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED,
                                 allowZip64=True) as archive:
                for k, name in enumerate(self.names):
                    archive.write(self.scratch / f"{k}.npy", arcname=f"{name}.npy")

        return write

    def close(self) -> None:
        """Remove the scratch folder (the finished file, once written, stays)."""
        for handle in self._handles:
            handle.close()
        shutil.rmtree(self.scratch, ignore_errors=True)

    def __enter__(self) -> BlockTable:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
