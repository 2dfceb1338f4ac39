"""The robots with a profile of their own, by name; every other robot gets ``GENERIC``."""

from __future__ import annotations

from hubo_arm.profile import GENERIC, RobotProfile


def profile_for(name: str) -> RobotProfile:
    """The profile of a robot by its name: the HUBO arm's, or ``GENERIC``."""
    if name == "hubo_arm":
        from hubo_arm.hubo.profile import HUBO

        return HUBO
    return GENERIC
