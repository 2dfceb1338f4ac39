"""The software that wrote a stage file: this package's version and those of the libraries
whose arithmetic its numbers depend on (a re-run with other versions may differ in the last
digits, so every stage file says which ones made it)."""

from __future__ import annotations

import platform
from functools import cache


@cache
def software_versions() -> dict[str, str]:
    """``{"hubo-arm", "python", "pinocchio", "numpy", "scipy"}`` version strings."""
    import numpy
    import pinocchio
    import scipy

    from hubo_arm import __version__

    return {"hubo-arm": __version__, "python": platform.python_version(),
            "pinocchio": str(pinocchio.__version__), "numpy": numpy.__version__,
            "scipy": scipy.__version__}
