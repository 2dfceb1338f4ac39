"""File output for the stages: atomic writes (a failure never leaves half a file)."""

from identification.atomic import (  # noqa: F401  (re-exported)
    atomic_write,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
)
