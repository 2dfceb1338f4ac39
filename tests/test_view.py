"""The Meshcat viewer: the HTML export holds the arm's geometry and an animation that follows
forward kinematics, opens without a network, and shows the arm in headless Chromium, as
does the live viewer."""

from __future__ import annotations

import json
import queue
import re
import shutil
import subprocess
import threading
import urllib.request
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pinocchio as pin
import pytest

from hubo_arm import viewer
from hubo_arm.cli import main
from hubo_arm.errors import HuboArmError
from identification.trajectories.fourier import FourierTrajectory

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="headless Chromium not installed (apt-get install chromium)")


def swing(robot, duration: float = 2.0, samples: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """A motion within the excitation limits: every joint swings through 80 % of its range."""
    t = np.linspace(0.0, duration, samples)
    low, high = robot.q_exc_lower, robot.q_exc_upper
    phase = 2 * np.pi * t[:, None] / duration + np.arange(robot.nv)[None, :]
    return t, 0.5 * (low + high) + 0.4 * (high - low) * np.sin(phase)


@pytest.fixture(scope="module")
def hubo_page(hubo, tmp_path_factory):
    t, q = swing(hubo)
    path = viewer.export_html(hubo, t, q, tmp_path_factory.mktemp("view") / "hubo.html")
    return path, path.read_text(), t, q


def commands_of(page: str, kind: str) -> list[dict]:
    return [c for c in viewer.unpack_commands(page) if c["type"] == kind]


def node(geometry) -> str:
    return f"/meshcat/{viewer.ROOT_NODE}/visuals/{geometry.name}"


# ----------------------------------------------------------------------------- the page


def test_html_holds_every_geometry_of_the_arm(hubo, hubo_page):
    import coal

    _, page, _, _ = hubo_page
    objects = {c["path"]: c["object"] for c in commands_of(page, "set_object")}
    assert hubo.visual_model.ngeoms > 5
    for geometry in hubo.visual_model.geometryObjects:
        lowered = objects[node(geometry)]
        shape = lowered["geometries"][0]
        g = geometry.geometry
        if isinstance(g, coal.Sphere):
            assert shape["type"] == "SphereGeometry" and shape["radius"] == pytest.approx(g.radius)
        elif isinstance(g, coal.Box):
            dims = [shape["width"], shape["height"], shape["depth"]]
            assert shape["type"] == "BoxGeometry"
            assert dims == pytest.approx(list(2 * g.halfSide))
        elif isinstance(g, coal.Cylinder):
            assert shape["type"] == "CylinderGeometry"
            assert shape["radiusTop"] == pytest.approx(g.radius)
            assert shape["height"] == pytest.approx(2 * g.halfLength)
        else:
            pytest.fail(f"unexpected HUBO geometry {type(g).__name__}")
        rgb = [int(c * 255) for c in geometry.meshColor[:3]]
        assert lowered["materials"][0]["color"] == rgb[0] * 65536 + rgb[1] * 256 + rgb[2]


def test_html_animation_follows_forward_kinematics(hubo, hubo_page):
    _, page, t, q = hubo_page
    (command,) = commands_of(page, "set_animation")
    assert command["options"]["play"] is True and command["options"]["repetitions"] > 1000
    clips = {a["path"]: a["clip"] for a in command["animations"]}
    assert set(clips) == {node(g) for g in hubo.visual_model.geometryObjects}
    frames = int(np.floor((t[-1] - t[0]) * viewer.FPS + 1e-9)) + 1
    data = hubo.model.createData()
    moved = 0.0
    for geometry in hubo.visual_model.geometryObjects:
        clip = clips[node(geometry)]
        assert clip["fps"] == pytest.approx(viewer.FPS)
        tracks = {tr["name"]: tr["keys"] for tr in clip["tracks"]}
        positions, quaternions = tracks[".position"], tracks[".quaternion"]
        assert [k["time"] for k in positions] == list(range(frames))
        for k in (0, frames // 3, frames - 1):
            qk = np.array([np.interp(k / viewer.FPS, t, q[:, j]) for j in range(hubo.nv)])
            pin.forwardKinematics(hubo.model, data, qk)
            pose = data.oMi[geometry.parentJoint] * geometry.placement
            assert positions[k]["value"] == pytest.approx(list(pose.translation), abs=1e-12)
            x, y, z, w = quaternions[k]["value"]
            rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
            assert np.allclose(rotation, pose.rotation, atol=1e-9)
        values = np.array([k["value"] for k in positions])
        moved = max(moved, float(np.ptp(values, axis=0).max()))
    assert moved > 0.05  # the hand travels (m)


def test_speed_scales_the_number_of_frames(hubo):
    t, q = swing(hubo)
    slow = viewer.build_scene(hubo, t, q, speed=0.5)
    fast = viewer.build_scene(hubo, t, q, speed=2.0)
    assert slow["frames"] == 2 * 30 * 2 + 1 and fast["frames"] == 2 * 30 // 2 + 1
    with pytest.raises(HuboArmError, match="speed must be a positive number"):
        viewer.build_scene(hubo, t, q, speed=0.0)


def test_the_same_motion_gives_the_same_page(hubo, hubo_page, tmp_path):
    """Written again (a stage re-run), the page is the same bytes: meshcat's object ids are
    numbered, not drawn from the clock; each id is still unique within the page."""
    path, page, t, q = hubo_page
    again = viewer.export_html(hubo, t, q, tmp_path / "again.html")
    assert again.read_bytes() == path.read_bytes()
    ids = [c["object"]["object"]["uuid"] for c in commands_of(page, "set_object")
           if "uuid" in c["object"].get("object", {})]
    assert ids and len(ids) == len(set(ids))


def test_html_is_self_contained(hubo_page):
    _, page, _, _ = hubo_page
    assert "MeshCat.Viewer" in page and len(page) > 500_000  # the JS bundle is inlined
    urls = set(re.findall(r"https?://[A-Za-z0-9./_-]+", page))
    assert urls <= {"http://www.w3.org/1999/xhtml"}  # an XML namespace, never fetched
    script = page.split('id="hubo-arm-commands"', 1)[1]
    assert "connect(" not in script and "fetch(" not in script


def test_panda_meshes_are_embedded(panda):
    t, q = swing(panda, duration=0.1, samples=2)
    scene = viewer.build_scene(panda, t, q)
    objects = {c["path"]: c for c in scene["commands"] if c["type"] == "set_object"}
    for geometry in panda.visual_model.geometryObjects:
        lowered = objects[node(geometry)]["object"]["object"]
        assert lowered["type"] == "_meshfile_object" and lowered["format"] == "dae"
        assert "<COLLADA" in lowered["data"]


# ----------------------------------------------------------------------------- inputs


def write_traj(path: Path, robot, names=None) -> FourierTrajectory:
    rng = np.random.default_rng(3)
    trajectory = FourierTrajectory(0.5 * (robot.q_exc_lower + robot.q_exc_upper),
                                   0.05 * rng.standard_normal((3, robot.nv)),
                                   0.05 * rng.standard_normal((3, robot.nv)), 2 * np.pi / 4.0)
    path.write_text(json.dumps({"robot": robot.name,
                                "joint_names": names or robot.joint_names,
                                **trajectory.to_dict()}))
    return trajectory


def test_trajectory_and_run_inputs(hubo, tmp_path):
    trajectory = write_traj(tmp_path / "traj.json", hubo)
    t, q = viewer.trajectory_samples(tmp_path / "traj.json", hubo)
    assert t[0] == 0.0 and t[-1] == pytest.approx(4.0)
    assert np.allclose(q, trajectory.evaluate(t)[0])
    write_traj(tmp_path / "bad.json", hubo, names=[f"j{i}" for i in range(hubo.nv)])
    with pytest.raises(HuboArmError, match="bad.json: joint names"):
        viewer.trajectory_samples(tmp_path / "bad.json", hubo)

    run = tmp_path / "run" / "control"
    run.mkdir(parents=True)
    np.savez(run / "control.npz", t=t, q=q)
    t2, q2 = viewer.run_samples(tmp_path / "run", hubo)
    assert np.array_equal(t2, t) and np.array_equal(q2, q)
    np.savez(tmp_path / "short.npz", t=t, q=q[:, :3])
    with pytest.raises(HuboArmError, match="3 joint columns but robot hubo_arm has 6"):
        viewer.run_samples(tmp_path / "short.npz", hubo)
    np.savez(tmp_path / "noq.npz", t=t)
    with pytest.raises(HuboArmError, match="missing array 'q'"):
        viewer.run_samples(tmp_path / "noq.npz", hubo)
    with pytest.raises(HuboArmError, match="no control.npz"):
        viewer.run_samples(tmp_path / "nowhere", hubo)


def test_view_cli_writes_html_and_reports_bad_input(hubo, tmp_path, capsys):
    write_traj(tmp_path / "traj.json", hubo)
    out = tmp_path / "out.html"
    code = main(["view", "--trajectory", str(tmp_path / "traj.json"), "--html", str(out),
                 "--speed", "2", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["html"] == str(out) and summary["speed"] == 2.0
    assert len(commands_of(out.read_text(), "set_animation")) == 1
    code = main(["view", "--trajectory", str(tmp_path / "missing.json"), "--html", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "missing.json" in err
    code = main(["view", "--trajectory", str(tmp_path / "traj.json"), "--html", str(out),
                 "--speed", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--speed must be positive" in err
    with pytest.raises(SystemExit) as exit_info:  # neither --trajectory nor --run
        main(["view", "--html", str(out)])
    assert exit_info.value.code == 2


# ----------------------------------------------------------------------------- browser


# Chromium's start and the page's scripts slow down with the machine's load (70 s seen at a
# load average of 10 on 2 cores): a generous bound per try, and a second try with a fresh
# profile if the first one hangs. Whatever the load, the picture must still show the arm.
SCREENSHOT_TIMEOUT = 300.0  # s
SCREENSHOT_TRIES = 2


def screenshot(url: str, folder: Path, name: str) -> np.ndarray:
    """Headless Chromium's 800 x 600 screenshot of ``url`` as RGB floats in [0, 1]."""
    png = folder / f"{name}.png"
    stderr = ""
    for attempt in range(SCREENSHOT_TRIES):
        command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync",
                   f"--user-data-dir={folder / f'chromium-{name}-{attempt}'}",
                   f"--screenshot={png}", "--window-size=800,600",
                   "--virtual-time-budget=4000", url]
        try:
            result = subprocess.run(command, capture_output=True, text=True,
                                    timeout=SCREENSHOT_TIMEOUT)
            stderr = result.stderr
        except subprocess.TimeoutExpired as exc:
            stderr = f"timed out after {exc.timeout} s"
            continue
        if png.is_file():
            break
    assert png.is_file(), stderr[-2000:]
    return mpimg.imread(png)[..., :3]


def arm_pixels(image: np.ndarray, empty: np.ndarray) -> np.ndarray:
    """Mask of the central-region pixels that differ from the same scene without the arm."""
    diff = np.abs(image - empty).max(axis=2) > 0.15
    mask = np.zeros_like(diff)
    mask[60:540, 100:700] = diff[60:540, 100:700]  # skip the GUI bar and the caption
    return mask


def blue_joint_pixels(image: np.ndarray, mask: np.ndarray) -> int:
    """Masked pixels of the HUBO joint spheres' blue (0.15, 0.35, 0.75), shaded."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    blue = (b > 0.35) & (b > r + 0.2) & (b > g + 0.1) & (g > r)
    return int((blue & mask).sum())


@pytest.fixture(scope="module")
def empty_page(hubo, hubo_page, tmp_path_factory):
    """The exported scene with the arm's geometry left out: same camera, axes, animation."""
    _, page, _, _ = hubo_page
    commands = [c for c in viewer.unpack_commands(page)
                if not (c["type"] == "set_object" and "/visuals/" in c["path"])]
    path = tmp_path_factory.mktemp("empty") / "empty.html"
    path.write_text(viewer.page_from_commands(commands, "empty"))
    return path


@pytest.fixture(scope="module")
def empty_screenshot(empty_page, tmp_path_factory):
    """Chromium's screenshot of the scene without the arm."""
    if CHROMIUM is None:
        pytest.skip("headless Chromium not installed (apt-get install chromium)")
    return screenshot(empty_page.as_uri(), tmp_path_factory.mktemp("shots"), "empty")


@needs_chromium
def test_exported_html_shows_the_arm_in_chromium(hubo_page, empty_screenshot, tmp_path):
    path, _, _, _ = hubo_page
    image = screenshot(path.as_uri(), tmp_path, "exported")
    empty = empty_screenshot
    background = np.array(viewer.BACKGROUND)
    assert np.abs(empty[300, 20] - background).max() < 0.03  # the plain background
    mask = arm_pixels(image, empty)
    assert mask.sum() > 1500, mask.sum()
    # The joint spheres' blue, far more of it than the thin z axis line of the empty scene.
    assert blue_joint_pixels(image, mask) > 3 * blue_joint_pixels(empty, np.ones_like(mask))
    rows, cols = np.nonzero(mask)
    assert 150 < cols.mean() < 650 and 100 < rows.mean() < 500  # the arm stands mid-image


@needs_chromium
def test_live_viewer_shows_the_arm_in_chromium(hubo, hubo_page, empty_screenshot, tmp_path):
    _, _, t, q = hubo_page
    urls: queue.Queue[str] = queue.Queue()
    errors: list[BaseException] = []
    stop = threading.Event()

    def serve() -> None:
        try:
            viewer.serve(hubo, t, q, duration=2 * SCREENSHOT_TIMEOUT * SCREENSHOT_TRIES,
                         on_url=urls.put, out=lambda _m: None,
                         stop=stop)
        except BaseException as exc:  # noqa: BLE001 - reported by the test below
            errors.append(exc)
            urls.put("")

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        url = urls.get(timeout=SCREENSHOT_TIMEOUT)
        assert not errors, errors
        assert url.startswith("http://127.0.0.1:")
        image = screenshot(url, tmp_path, "live")
    finally:
        stop.set()
        thread.join(timeout=30)
    assert not thread.is_alive()
    mask = arm_pixels(image, empty_screenshot)
    assert mask.sum() > 1500, mask.sum()
    assert blue_joint_pixels(image, mask) > 3 * blue_joint_pixels(
        empty_screenshot, np.ones_like(mask))
    with pytest.raises(OSError):  # the server is shut down
        urllib.request.urlopen(url, timeout=2)


def test_collision_shapes_obstacles_and_closest_approach_are_drawn(hubo, tmp_path, capsys):
    from identification.excitation.collision import parse_obstacles

    obstacles = parse_obstacles({"obstacles": [
        {"name": "table", "type": "box", "size": [0.5, 0.6, 0.02], "position": [0.45, 0.25, -0.4]},
        {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": -0.9}]})
    t, q = swing(hubo, samples=21)
    checker = hubo.collision_checker(obstacles=obstacles)
    closest = viewer.closest_approach(hubo, checker, t, q)
    # the marked points are the pair's nearest (or deepest) points, the distance apart
    p1, p2 = (np.array(p) for p in closest["points"])
    assert np.linalg.norm(p1 - p2) == pytest.approx(abs(closest["distance"]), abs=1e-6)
    assert closest["distance"] == pytest.approx(checker.distances(q).min())
    extras = viewer.SceneExtras(show_collision=True, obstacles=obstacles, closest=closest)
    scene = viewer.build_scene(hubo, t, q, extras=extras)
    objects = {c["path"]: c["object"] for c in scene["commands"] if c["type"] == "set_object"}
    root = f"/meshcat/{viewer.ROOT_NODE}"
    box = objects[f"{root}/obstacles/table"]["geometries"][0]
    assert [box["width"], box["height"], box["depth"]] == pytest.approx([0.5, 0.6, 0.02])
    assert f"{root}/obstacles/floor" in objects and f"{root}/closest/line" in objects
    transforms = {c["path"]: c["matrix"] for c in scene["commands"]
                  if c["type"] == "set_transform"}
    table = np.array(transforms[f"{root}/obstacles/table"]).reshape(4, 4).T
    assert table[:3, 3] == pytest.approx([0.45, 0.25, -0.4])
    marker = np.array(transforms[f"{root}/closest/point_0"]).reshape(4, 4).T
    assert marker[:3, 3] == pytest.approx(p1)
    (animation,) = [c for c in scene["commands"] if c["type"] == "set_animation"]
    animated = {a["path"] for a in animation["animations"]}
    for geometry in hubo.collision_model.geometryObjects:
        assert f"{root}/collisions/{geometry.name}" in animated
    visible = [c for c in scene["commands"] if c["type"] == "set_property"
               and c["path"] == f"{root}/collisions" and c["property"] == "visible"]
    assert visible[-1]["value"] is True
    # the command line: the obstacles recorded in traj.json, the closest approach reported
    path = tmp_path / "obstacles.json"
    path.write_text(json.dumps({"obstacles": [o.to_dict() for o in obstacles]}))
    traj = tmp_path / "traj.json"
    traj.write_text(json.dumps({**FourierTrajectory(
        0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), np.full((2, 6), 0.1), np.zeros((2, 6)),
        0.6).to_dict(), "collision": {"obstacles": [o.to_dict() for o in obstacles]}}))
    code = main(["view", "--trajectory", str(traj), "--collision", "--html",
                 str(tmp_path / "v.html"), "--json", "--quiet"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["obstacles"] == ["table", "floor"]
    assert summary["closest_approach"]["distance"] > -1.0
    code = main(["view", "--trajectory", str(traj), "--obstacles", str(tmp_path / "no.json"),
                 "--html", str(tmp_path / "w.html"), "--quiet"])
    assert code == 2 and "obstacle file not found" in capsys.readouterr().err
