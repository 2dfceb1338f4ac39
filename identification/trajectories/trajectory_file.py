"""Trajectory files of any kind: the Fourier excitation or the point-to-point motion.

A JSON object with ``"kind": "point-to-point"`` is a ``PointToPointTrajectory``;
without ``kind`` (or ``"kind": "fourier"``) it is a ``FourierTrajectory`` (the
files ``hubo-arm excite`` writes). Both have ``period``, ``n_joints`` and
``evaluate(t) -> (q, qd, qdd)``.
"""

from __future__ import annotations

import os
from typing import Any

from identification.errors import DataError
from identification.io.json_file import read_json_object
from identification.trajectories.fourier import FourierTrajectory
from identification.trajectories.point_to_point import KIND as POINT_TO_POINT
from identification.trajectories.point_to_point import PointToPointTrajectory

KINDS = ("fourier", POINT_TO_POINT)


def trajectory_from_dict(data: dict[str, Any], where: str = "trajectory"
                         ) -> FourierTrajectory | PointToPointTrajectory:
    """The trajectory described by ``data`` (dispatch on ``kind``)."""
    kind = data.get("kind", "fourier")
    if kind == POINT_TO_POINT:
        return PointToPointTrajectory.from_dict(data, where)
    if kind == "fourier":
        return FourierTrajectory.from_dict(data, where)
    raise DataError(f"{where}: unknown trajectory kind '{kind}' (known: {', '.join(KINDS)})",
                    file=where)


def load_any_trajectory(path: str | os.PathLike
                        ) -> tuple[FourierTrajectory | PointToPointTrajectory, dict[str, Any]]:
    """Read a trajectory file of any kind: the trajectory and the whole file as a dict."""
    where = str(path)
    data = read_json_object(path, "trajectory file")
    trajectory = trajectory_from_dict(data, where)
    names = data.get("joint_names")
    if names is not None and (not isinstance(names, list) or len(names) != trajectory.n_joints
                              or not all(isinstance(name, str) for name in names)):
        raise DataError(f"{where}: 'joint_names' must list {trajectory.n_joints} names "
                         "(one per joint of the trajectory)", file=where)
    return trajectory, data
