"""Reading JSON input files with one-line errors that name the file."""

from __future__ import annotations

import json
import os
from typing import Any


def read_json_object(path: str | os.PathLike, what: str = "file") -> dict[str, Any]:
    """The JSON object in ``path``; ValueError naming the file if it is missing or not JSON."""
    where = str(path)
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError as exc:
        raise ValueError(f"{where}: {what} not found") from exc
    except IsADirectoryError as exc:
        raise ValueError(f"{where}: is a folder, not a {what}") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{where}: not a text (UTF-8) {what}") from exc
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object in the {what}")
    return data
