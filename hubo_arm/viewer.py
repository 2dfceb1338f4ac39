"""Show an arm moving along a joint trajectory in Meshcat: live in the browser, or as one HTML file.

``serve`` starts a Meshcat server, prints its URL and streams the poses in real time
until Ctrl-C. ``export_html`` writes a self-contained page (the Meshcat JavaScript
bundle, the geometry and a looping animation inlined; nothing is fetched from the
network) that opens from disk without a server. Both take the robot's visual
geometry (primitives or meshes) from ``robot.visual_model``; times in s, angles in rad.
"""

from __future__ import annotations

import base64
import contextlib
import html
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import types
import uuid
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hubo_arm.errors import HuboArmError
from identification.io.atomic import atomic_write_text

FPS = 30.0  # frames per second of the animation
MAX_FRAMES = 3600  # an HTML animation longer than this is sampled more coarsely
ROOT_NODE = "pinocchio"  # the robot's node under /meshcat, as in Pinocchio's visualizer
BACKGROUND = [0.93, 0.95, 0.97]  # plain background (RGB 0-1), also what the browser test expects


def _meshcat():
    """The ``meshcat`` package (its server module's pyzmq deprecation warning silenced)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation  # noqa: F401
        import meshcat.transformations  # noqa: F401
        import meshcat.visualizer  # noqa: F401
    return meshcat


# ----------------------------------------------------------------------------- inputs


def check_trajectory(robot, t: np.ndarray, q: np.ndarray, where: str = "trajectory") -> tuple[
    np.ndarray, np.ndarray
]:
    """``t`` (s, increasing) and ``q`` (rad, one column per joint) as float arrays, checked."""
    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q.reshape(-1, 1)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise HuboArmError(f"{where}: q has shape {q.shape}, expected ({t.size}, {robot.nv})")
    if q.shape[1] != robot.nv:
        raise HuboArmError(
            f"{where}: {q.shape[1]} joint columns but robot {robot.name} has {robot.nv} joints"
        )
    if t.size == 0:
        raise HuboArmError(f"{where}: no samples")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise HuboArmError(f"{where}: non-finite time or joint value")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise HuboArmError(f"{where}: time is not strictly increasing")
    return t, q


def trajectory_samples(path: str | os.PathLike, robot, rate: float = 2 * FPS) -> tuple[
    np.ndarray, np.ndarray
]:
    """One period of the trajectory file ``path`` (Fourier or point-to-point) sampled at
    ``rate`` Hz: (t, q)."""
    from identification.trajectories.trajectory_file import load_any_trajectory

    trajectory, data = load_any_trajectory(path)
    names = data.get("joint_names")
    if names is not None and list(names) != robot.joint_names:
        raise HuboArmError(
            f"{path}: joint names {list(names)} do not match robot {robot.name} "
            f"({robot.joint_names}); pass the matching --robot"
        )
    count = max(2, int(math.ceil(trajectory.period * rate)) + 1)
    t = np.linspace(0.0, trajectory.period, count)
    q = trajectory.evaluate(t)[0]
    return check_trajectory(robot, t, q, str(path))


def motion_title(robot, path: str | os.PathLike) -> str:
    """The page's title for the motion in ``path``, from what the file says it is (the
    same whether the pipeline or ``hubo-arm view`` draws it): an optimised excitation, a
    random test trajectory, another trajectory file, or a control run (its start)."""
    from identification.io.json_file import read_json

    source = Path(path)
    kind = "joint trajectory"
    try:
        if source.suffix == ".json":
            content = read_json(source)
            if isinstance(content, dict) and "criterion" in content:
                kind = ("excitation trajectory" if content.get("generator") is None
                        else "test trajectory")
        else:
            folder = source.parent if source.is_file() else source
            settings = read_json(folder / "summary.json").get("settings") or {}
            kind = f"adaptive control ({settings.get('init', '?')} start)"
    except (OSError, ValueError, AttributeError):
        pass
    return f"{robot.name}: {kind} ({source.name})"


def run_samples(run_dir: str | os.PathLike, robot) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of a control run: ``control.npz`` in ``run_dir`` or in its control folders."""
    root = Path(run_dir)
    candidates = [
        root,
        root / "control.npz",
        root / "control" / "control.npz",
        root / "control" / "identified" / "control.npz",
    ]
    path = next((c for c in candidates if c.is_file()), None)
    if path is None:
        raise HuboArmError(f"{root}: no control.npz (looked in {root} and {root / 'control'})")
    if not zipfile.is_zipfile(path):
        raise HuboArmError(f"{path}: not a readable NPZ file (not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in ("t", "q") if k not in npz.files]
            if missing:
                raise HuboArmError(f"{path}: missing array '{missing[0]}'")
            t, q = np.array(npz["t"]), np.array(npz["q"])
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, HuboArmError):
            raise
        raise HuboArmError(f"{path}: not a readable NPZ file: {exc}") from exc
    if not (np.issubdtype(t.dtype, np.number) and np.issubdtype(q.dtype, np.number)):
        raise HuboArmError(f"{path}: arrays 't' and 'q' must be numeric")
    return check_trajectory(robot, t, q, str(path))


def resample(t: np.ndarray, q: np.ndarray, speed: float = 1.0, fps: float = FPS) -> tuple[
    np.ndarray, np.ndarray, float
]:
    """Frames for playback at ``speed`` x real time: (sample times s, q per frame, fps)."""
    if not (speed > 0 and math.isfinite(speed)):
        raise HuboArmError(f"speed must be a positive number, got {speed}")
    duration = (t[-1] - t[0]) / speed  # s of playback
    count = int(math.floor(duration * fps + 1e-9)) + 1
    if count > MAX_FRAMES:
        fps = (MAX_FRAMES - 1) / duration
        count = MAX_FRAMES
    times = t[0] + np.arange(count) * speed / fps
    times = np.minimum(times, t[-1])
    frames = np.column_stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])])
    return times, frames, fps


# ----------------------------------------------------------------------------- scene


class RecordingWindow:
    """A stand-in for a Meshcat window that keeps the commands instead of sending them."""

    def __init__(self) -> None:
        self.commands: list[dict[str, Any]] = []

    def send(self, command: Any) -> None:
        """Keep the lowered command (a msgpack-able dict)."""
        self.commands.append(command.lower())

    def get_image(self) -> None:  # pragma: no cover - only its presence is checked
        raise NotImplementedError("a recording window has no image")


def _pin_visualizer(robot, viewer, collision_color=None):
    """Pinocchio's Meshcat visualizer of ``robot`` drawing into ``viewer``."""
    _meshcat()
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
    viz.initViewer(viewer=viewer)
    viz.loadViewerModel(rootNodeName=ROOT_NODE, collision_color=collision_color)
    return viz


# ----------------------------------------------------------------------------- extras


COLLISION_COLOR = [0.95, 0.45, 0.15, 0.35]  # translucent orange collision shapes
OBSTACLE_COLOR = 0x8899AA
CLOSEST_COLOR = 0xD62728
HALFSPACE_SIZE = 3.0  # m, the drawn square of a half-space (its surface)


@dataclass
class SceneExtras:
    """What ``view`` can draw besides the arm: its collision shapes (animated with it), the
    obstacles of a workspace (base frame) and the closest approach (two red points joined
    by a line, where they are at that moment; see :func:`closest_approach`)."""

    show_collision: bool = False
    obstacles: list = field(default_factory=list)  # identification.excitation.collision.Obstacle
    closest: dict[str, Any] | None = None


def closest_approach(robot, checker, t: np.ndarray, q: np.ndarray) -> dict[str, Any] | None:
    """Smallest distance over ``checker``'s pairs along (t, q): time (s), distance (m),
    pair and the two nearest points (base frame, m); None when nothing is checked."""
    if checker.n_pairs == 0:
        return None
    distances = checker.distances(q)
    k, j = (int(i) for i in np.unravel_index(int(np.argmin(distances)), distances.shape))
    data, gm = robot.model.createData(), checker.geometry_model
    gd = pin.GeometryData(gm)
    pin.computeDistances(robot.model, data, gm, gd, q[k])
    result = gd.distanceResults[j]
    return {"time": float(t[k]), "distance": float(distances[k, j]),
            "pair": list(checker.pair_names[j]),
            "points": [np.asarray(result.getNearestPoint1(), dtype=float).tolist(),
                       np.asarray(result.getNearestPoint2(), dtype=float).tolist()]}


def _collision_poses(robot, q: np.ndarray) -> list[np.ndarray]:
    """World pose (4x4) of every collision geometry object at ``q``."""
    data = robot.model.createData()
    gdata = robot.collision_model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata)
    return [gdata.oMg[i].homogeneous.copy() for i in range(robot.collision_model.ngeoms)]


def _draw_obstacles(viewer, obstacles) -> None:
    g = _meshcat().geometry
    material = g.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=0.45, transparent=True)
    for obstacle in obstacles:
        node = viewer[f"{ROOT_NODE}/obstacles/{obstacle.name}"]
        if obstacle.kind == "box":
            node.set_object(g.Box(list(obstacle.size)), material)
            node.set_transform(obstacle.placement().homogeneous)
        elif obstacle.kind == "sphere":
            node.set_object(g.Sphere(obstacle.radius), material)
            node.set_transform(obstacle.placement().homogeneous)
        else:  # a thin square on the surface, centred at the point nearest the base
            normal = np.array(obstacle.normal)
            helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.eye(3)[1]
            x = np.cross(helper, normal)
            x /= np.linalg.norm(x)
            pose = np.eye(4)
            pose[:3, :3] = np.column_stack([x, np.cross(normal, x), normal])
            pose[:3, 3] = normal * (obstacle.offset - 0.001)
            node.set_object(g.Box([HALFSPACE_SIZE, HALFSPACE_SIZE, 0.002]), material)
            node.set_transform(pose)


def _draw_closest(viewer, closest: dict[str, Any]) -> None:
    g = _meshcat().geometry
    tf = _meshcat().transformations
    material = g.MeshLambertMaterial(color=CLOSEST_COLOR)
    for index, point in enumerate(closest["points"]):
        node = viewer[f"{ROOT_NODE}/closest/point_{index}"]
        node.set_object(g.Sphere(0.008), material)
        node.set_transform(tf.translation_matrix(point))
    line = np.array(closest["points"], dtype=np.float32).T  # (3, 2)
    viewer[f"{ROOT_NODE}/closest/line"].set_object(
        g.Line(g.PointsGeometry(line), g.LineBasicMaterial(color=CLOSEST_COLOR, linewidth=3)))


def _draw_extras(viewer, viz, extras: SceneExtras | None) -> None:
    """Obstacles, closest approach and the visibility of the collision shapes."""
    if extras is None:
        return
    if extras.show_collision:
        viz.displayCollisions(True)
    _draw_obstacles(viewer, extras.obstacles)
    if extras.closest is not None:
        _draw_closest(viewer, extras.closest)


def _geometry_poses(robot, q: np.ndarray) -> list[np.ndarray]:
    """World pose (4x4, translation m) of every visual geometry object at ``q``."""
    data = robot.model.createData()
    gdata = robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return [gdata.oMg[i].homogeneous.copy() for i in range(robot.visual_model.ngeoms)]


def scene_bounds(robot, frames: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (m) and radius (m) of the geometry origins over the frames (a coarse bound)."""
    step = max(1, len(frames) // 40)
    points = [pose[:3, 3] for q in frames[::step] for pose in _geometry_poses(robot, q)]
    points.append(np.zeros(3))
    pts = np.array(points)
    low, high = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (low + high)
    radius = max(0.5 * float(np.linalg.norm(high - low)), 0.15)
    return centre, radius


def _quaternion_xyzw(rotation: np.ndarray) -> list[float]:
    quat = pin.Quaternion(rotation)
    return [float(quat.x), float(quat.y), float(quat.z), float(quat.w)]


def _stage(viewer, centre: np.ndarray, radius: float) -> None:
    """Centre the arm at the orbit target, axes at its base, camera around it, plain background."""
    tf = _meshcat().transformations

    viewer[ROOT_NODE].set_transform(tf.translation_matrix(-centre))
    axes = tf.translation_matrix(-centre) @ np.diag([*(3 * [min(1.0, radius)]), 1.0])
    viewer["/Axes"].set_transform(axes)  # the base frame, 0.5 m long at most
    viewer["/Grid"].set_property("visible", False)  # 0.5 m squares: too coarse for an arm
    viewer["/Background"].set_property("top_color", BACKGROUND)
    viewer["/Background"].set_property("bottom_color", BACKGROUND)
    distance = 2.4 * radius
    # The camera node is in three.js axes (y up): world (x, y, z) is three.js (x, z, -y).
    direction = np.array([0.55, 0.7, 0.45])
    direction /= np.linalg.norm(direction)
    world = distance * direction
    viewer["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(world[0]), float(world[2]), float(-world[1])]
    )


@contextlib.contextmanager
def _sequential_ids() -> Iterator[None]:
    """Meshcat names each geometry and material by ``uuid.uuid1()`` (the clock and the
    host); within this context they are numbered instead, so the same scene gives the same
    page, byte for byte (only uniqueness within a page matters)."""
    geometry = _meshcat().geometry
    counter = itertools.count(1)
    original = geometry.uuid
    geometry.uuid = types.SimpleNamespace(uuid1=lambda: uuid.UUID(int=next(counter)))
    try:
        yield
    finally:
        geometry.uuid = original


def build_scene(robot, t: np.ndarray, q: np.ndarray, speed: float = 1.0,
                extras: SceneExtras | None = None) -> dict[str, Any]:
    """``_build_scene`` with numbered object ids (``_sequential_ids``)."""
    with _sequential_ids():
        return _build_scene(robot, t, q, speed, extras)


def _build_scene(robot, t: np.ndarray, q: np.ndarray, speed: float = 1.0,
                 extras: SceneExtras | None = None) -> dict[str, Any]:
    """The Meshcat commands that draw ``robot`` and animate it along (t, q).

    Returns ``{"commands": [...lowered commands...], "fps", "frames", "duration"}``;
    the last command is the looping ``set_animation``. ``extras``: collision shapes,
    obstacles and the closest approach (:class:`SceneExtras`).
    """
    meshcat = _meshcat()
    Animation = meshcat.animation.Animation

    robot = with_contained_meshes(robot)
    t, q = check_trajectory(robot, t, q)
    times, frames, fps = resample(t, q, speed)
    window = RecordingWindow()
    viewer = meshcat.Visualizer(window=window)
    show_collision = extras is not None and extras.show_collision
    viz = _pin_visualizer(robot, viewer, COLLISION_COLOR if show_collision else None)
    viz.display(frames[0])
    centre, radius = scene_bounds(robot, frames)
    _stage(viewer, centre, radius)
    _draw_extras(viewer, viz, extras)

    animation = Animation(default_framerate=fps)
    objects = list(robot.visual_model.geometryObjects)
    nodes = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in objects]
    if show_collision:
        objects += list(robot.collision_model.geometryObjects)
        nodes += [viz.getViewerNodeName(g, pin.GeometryType.COLLISION)
                  for g in robot.collision_model.geometryObjects]
    for k, qk in enumerate(frames):
        poses = _geometry_poses(robot, qk)
        if show_collision:
            poses += _collision_poses(robot, qk)
        with animation.at_frame(viewer, k) as frame:
            for obj, node, pose in zip(objects, nodes, poses, strict=True):
                target = frame[node]
                clip = target.get_clip()
                clip.set_property(k, "position", "vector3", [float(v) for v in pose[:3, 3]])
                clip.set_property(k, "quaternion", "quaternion", _quaternion_xyzw(pose[:3, :3]))
                scale = np.asarray(obj.meshScale, dtype=float)
                if not np.allclose(scale, 1.0):
                    clip.set_property(k, "scale", "vector3", [float(v) for v in scale])
    viewer.set_animation(animation, play=True, repetitions=1_000_000)
    return {
        "commands": window.commands,
        "fps": fps,
        "frames": int(len(frames)),
        "duration": float(t[-1] - t[0]),
        "sample_times": times,
        "q_frames": frames,
    }


# ----------------------------------------------------------------------------- HTML


def _meshcat_bundle() -> str:
    """The text of Meshcat's browser bundle ``main.min.js`` (three.js included)."""
    path = Path(_meshcat().__file__).parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():
        raise HuboArmError(f"{path}: Meshcat's viewer bundle is missing; reinstall meshcat")
    return path.read_text(encoding="utf-8")


def pack_commands(commands: list[dict[str, Any]]) -> list[str]:
    """Each command as base64 of its msgpack encoding (what the Meshcat viewer decodes)."""
    import umsgpack

    return [base64.b64encode(umsgpack.packb(c)).decode("ascii") for c in commands]


def unpack_commands(page: str) -> list[dict[str, Any]]:
    """The Meshcat commands stored in a page written by ``export_html``."""
    import umsgpack

    start_tag = '<script type="application/json" id="hubo-arm-commands">'
    start = page.find(start_tag)
    if start < 0:
        raise HuboArmError("not a hubo-arm viewer page (no command block)")
    end = page.find("</script>", start)
    blobs = json.loads(page[start + len(start_tag) : end])
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#hubo-arm-caption {{ position: fixed; left: 8px; bottom: 8px; font: 13px sans-serif;
  color: #333; background: rgba(255,255,255,0.7); padding: 2px 6px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="hubo-arm-caption">{caption}</div>
<script>
{bundle}
</script>
<script type="application/json" id="hubo-arm-commands">{commands}</script>
<script>
(function () {{
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var blobs = JSON.parse(document.getElementById("hubo-arm-commands").textContent);
  for (var i = 0; i < blobs.length; i++) {{
    var text = atob(blobs[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) {{ bytes[j] = text.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  window.hubo_arm_viewer = viewer;
}})();
</script>
</body>
</html>
"""


def page_from_commands(commands: list[dict[str, Any]], title: str, caption: str = "") -> str:
    """A self-contained Meshcat page replaying ``commands`` in order (``caption`` is HTML)."""
    # "</" cannot appear inside the JSON block: base64 and JSON punctuation never make it.
    return PAGE.format(
        title=html.escape(title),
        caption=caption,
        bundle=_meshcat_bundle(),
        commands=json.dumps(pack_commands(commands)),
    )


def render_html(robot, t: np.ndarray, q: np.ndarray, speed: float = 1.0,
                title: str | None = None, extras: SceneExtras | None = None) -> str:
    """The self-contained HTML page animating ``robot`` along (t, q) at ``speed`` x real time."""
    scene = build_scene(robot, t, q, speed, extras)
    title = title or f"{robot.name}: joint trajectory"
    caption = (
        f"{html.escape(title)} &middot; {scene['duration']:.2f} s at {speed:g}x, "
        f"{scene['frames']} frames, looping &middot; drag to orbit, scroll to zoom"
    )
    closest = extras.closest if extras is not None else None
    if closest is not None:
        caption += html.escape(
            f" · closest approach (red): {closest['distance']:.3f} m, {closest['pair'][0]} / "
            f"{closest['pair'][1]} at t = {closest['time']:.2f} s")
    return page_from_commands(scene["commands"], title, caption)


def export_html(robot, t: np.ndarray, q: np.ndarray, path: str | os.PathLike,
                speed: float = 1.0, title: str | None = None,
                extras: SceneExtras | None = None) -> Path:
    """Write the self-contained HTML animation of (t, q) to ``path`` (atomically); returns it."""
    page = render_html(robot, t, q, speed, title, extras)
    return atomic_write_text(path, page)


# ----------------------------------------------------------------------------- live


def serve(robot, t: np.ndarray, q: np.ndarray, speed: float = 1.0,
          duration: float | None = None, on_url: Callable[[str], None] | None = None,
          out: Callable[[str], None] = print, stop: threading.Event | None = None,
          host: str = "127.0.0.1", warn: Callable[[str], None] | None = None,
          extras: SceneExtras | None = None) -> None:
    """Start a Meshcat server, print its URL and stream (t, q) in a loop at ``speed`` x real time.

    Runs until Ctrl-C (SIGINT) or SIGTERM, for ``duration`` s of wall time when given,
    or until ``stop`` is set; ``on_url`` gets the URL once the arm is loaded. The
    server listens on ``host`` only (default: this machine; any other host is warned
    about) and its subprocess is always shut down, also on SIGTERM.
    """
    from hubo_arm import meshcat_server

    meshcat = _meshcat()
    warn = warn or _warn
    if not meshcat_server.is_local(host):
        warn(f"the live viewer listens on {host}: anyone who can reach this machine on that "
             "interface can open it (the default, 127.0.0.1, is this machine only)")
    robot = with_contained_meshes(robot, warn)
    t, q = check_trajectory(robot, t, q)
    _, frames, fps = resample(t, q, speed)
    proc = window = None
    with _signals_as_interrupt() as interrupted:
        try:
            proc, zmq_url, _ = meshcat_server.start(host)
            viewer = meshcat.Visualizer(zmq_url=zmq_url)
            window = viewer.window
            url = viewer.url()
            out(f"Meshcat viewer of {robot.name}: {url}  (Ctrl-C to stop)")
            show_collision = extras is not None and extras.show_collision
            viz = _pin_visualizer(robot, viewer, COLLISION_COLOR if show_collision else None)
            viz.display(frames[0])
            centre, radius = scene_bounds(robot, frames)
            _stage(viewer, centre, radius)
            _draw_extras(viewer, viz, extras)
            if on_url is not None:
                on_url(url)
            start = time.monotonic()
            k = 0
            while (duration is None or time.monotonic() - start < duration) and not (
                stop is not None and stop.is_set()
            ):
                if interrupted.is_set():  # the signal's KeyboardInterrupt was swallowed
                    raise KeyboardInterrupt("signal")
                viz.display(frames[k % len(frames)])
                k += 1
                wait = start + k / fps - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
        finally:
            meshcat_server.stop(proc)
            try:
                window.zmq_socket.close(linger=0)
            except Exception:  # noqa: BLE001 - best effort, the server is gone already
                pass


@contextlib.contextmanager
def _signals_as_interrupt() -> Iterator[threading.Event]:
    """SIGTERM and SIGINT raise KeyboardInterrupt inside the block, in the main thread, so that
    cleanup runs (also where SIGINT was inherited as ignored, as in background jobs);
    elsewhere (a thread) nothing changes."""
    interrupted = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return

    def interrupt(signum, _frame):
        interrupted.set()  # also seen by the loop if a finalizer swallows the exception
        raise KeyboardInterrupt(f"signal {signum}")

    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield interrupted
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _warn(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- mesh reach


def allowed_mesh_roots(robot) -> list[Path]:
    """Folders meshes may come from: the URDF's folder, the robot's package folders, and
    the robot data installed with hubo-arm (bundled URDFs, example-robot-data)."""
    roots = [Path(robot.urdf_path).parent, *(Path(d) for d in robot.package_dirs)]
    roots.append(Path(__file__).resolve().parents[1] / "urdf")
    try:
        from hubo_arm.robot import example_robot_data_dir

        roots.append(example_robot_data_dir())
    except (HuboArmError, OSError):
        pass
    return [Path(os.path.realpath(r)) for r in roots]


def _is_mesh(obj) -> bool:
    """True if the geometry object was read from a mesh file (not a primitive)."""
    path = str(obj.meshPath)
    return bool(path) and (os.sep in path or "." in Path(path).name)


def mesh_outside(path: str, roots: list[Path]) -> bool:
    """True if ``path`` (links resolved) is in none of ``roots``."""
    real = Path(os.path.realpath(path))
    return not any(real == root or root in real.parents for root in roots)


def with_contained_meshes(robot, warn: Callable[[str], None] | None = None):
    """``robot`` with every mesh outside ``allowed_mesh_roots`` left out (one warning each).

    A URDF may name ``package://../../private.stl`` or an absolute path; its bytes would
    end up in the viewer (and in a self-contained HTML page). Primitives always stay.
    """
    import dataclasses

    warn = warn or _warn
    roots = allowed_mesh_roots(robot)
    models = {}
    for field_name in ("visual_model", "collision_model"):
        model = getattr(robot, field_name)
        objects = list(model.geometryObjects)
        outside = [k for k, g in enumerate(objects)
                   if _is_mesh(g) and mesh_outside(g.meshPath, roots)]
        if not outside:
            continue
        kept = pin.GeometryModel()
        for k, obj in enumerate(objects):
            if k not in outside:
                kept.addGeometryObject(obj)
        if field_name == "visual_model":
            for obj in (objects[k] for k in outside):
                warn(f"{robot.urdf_path}: mesh of '{obj.name}' ({obj.meshPath}) is outside the "
                     "URDF's folder and the package folders; it is not shown")
        models[field_name] = kept
    return dataclasses.replace(robot, **models) if models else robot
