"""The command line as a whole: it starts without the heavy libraries, and the defaults its
help shows are the library's own."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hubo_arm.cli import defaults

HEAVY = ("matplotlib", "scipy.signal", "scipy.optimize", "meshcat", "pinocchio")
STAGES = ("excite", "measure", "identify", "validate", "control", "export", "info", "view",
          "pipeline", "model", "point-to-point", "sample")


def modules_after(args: list[str]) -> set[str]:
    code = ("import sys, json, contextlib, io\n"
            "from hubo_arm.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n"
            f"        main({args!r})\n"
            "    except SystemExit:\n"
            "        pass\n"
            "print(json.dumps(sorted(sys.modules)))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("args", [["--help"], *[[s, "--help"] for s in STAGES]])
def test_help_imports_no_heavy_module(args):
    loaded = modules_after(args)
    assert not [m for m in HEAVY if m in loaded]


def test_the_probe_sees_heavy_imports():
    """The check can fail: running a stage's help after importing the stage shows them."""
    code = "import hubo_arm.stages.identify, sys; print('scipy.optimize' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == "True"


def test_help_defaults_equal_the_library_defaults():
    from hubo_arm.stages.control import DEFAULT_DURATION, DEFAULT_RATE
    from hubo_arm.stages.excite import DEFAULT_MAX_COND, PAPER_TARGET_COND, ExciteSettings
    from hubo_arm.stages.measure import MeasureSettings
    from identification.estimation.estimators import DEFAULT_MAX_CONDITION
    from identification.excitation.criteria import CRITERIA
    from identification.excitation.problem import DEFAULT_ACCEL_LIMIT, DEFAULT_SAMPLES
    from identification.excitation.search import DEFAULT_RESTARTS
    from identification.signal.filters import DEFAULT_CUTOFF

    assert defaults.CRITERIA == CRITERIA
    assert defaults.DEFAULT_ACCEL_LIMIT == DEFAULT_ACCEL_LIMIT
    assert defaults.DEFAULT_SAMPLES == DEFAULT_SAMPLES
    assert defaults.DEFAULT_ITERATIONS == ExciteSettings().iterations
    assert defaults.PAPER_TARGET_COND == PAPER_TARGET_COND and ExciteSettings().target_cond is None
    measure = MeasureSettings()
    assert (defaults.MEASURE_RATE, defaults.TORQUE_NOISE, defaults.POSITION_NOISE,
            defaults.FRICTION_OFFSET) == (measure.rate, measure.torque_noise,
                                          measure.position_noise, measure.friction_offset)
    assert defaults.DEFAULT_RESTARTS == DEFAULT_RESTARTS
    assert defaults.DEFAULT_MAX_COND == DEFAULT_MAX_COND
    from identification.excitation.collision import DEFAULT_MIN_DISTANCE

    assert defaults.DEFAULT_MIN_DISTANCE == DEFAULT_MIN_DISTANCE
    assert defaults.DEFAULT_CUTOFF == DEFAULT_CUTOFF
    from identification.streaming.cross_validation import COULOMB_SPEEDS, cutoff_candidates

    assert defaults.COULOMB_SPEEDS == COULOMB_SPEEDS
    assert defaults.CUTOFF_CANDIDATES == cutoff_candidates(1e9)
    assert defaults.DEFAULT_MAX_CONDITION == DEFAULT_MAX_CONDITION
    assert defaults.DEFAULT_DURATION == DEFAULT_DURATION
    assert defaults.DEFAULT_RATE == DEFAULT_RATE
    from control.slotine_li import ADAPTATIONS
    from hubo_arm.stages.control import GAIN_SOURCES, PLANTS, ControlSettings

    assert defaults.ADAPTATIONS == ADAPTATIONS
    assert defaults.GAIN_SOURCES == GAIN_SOURCES and defaults.PLANTS == PLANTS
    assert defaults.DEFAULT_ADAPTATION == ControlSettings().adaptation
    assert defaults.DEFAULT_GAINS == ControlSettings().gains
    assert defaults.DEFAULT_PLANT == ControlSettings().plant
    from hubo_arm.stages.identify import DEFAULT_FRICTION_MODEL
    from identification.logs.log_import import DEFAULT_GAP_FACTOR
    from identification.regressor.friction import FRICTION_MODELS

    assert defaults.FRICTION_MODELS == FRICTION_MODELS
    assert defaults.DEFAULT_FRICTION_MODEL == DEFAULT_FRICTION_MODEL
    assert defaults.DEFAULT_GAP_FACTOR == DEFAULT_GAP_FACTOR
    from hubo_arm.stages.validate import DEFAULT_MOVING_SPEED

    assert defaults.DEFAULT_MOVING_SPEED == DEFAULT_MOVING_SPEED


def test_importing_hubo_arm_changes_no_environment():
    code = ("import os; os.environ.pop('OPENBLAS_NUM_THREADS', None); import hubo_arm; "
            "hubo_arm.load_robot; print(os.environ.get('OPENBLAS_NUM_THREADS'))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == "None"


def test_version_names_the_toolkit_and_its_numerics(capsys):
    from importlib import metadata

    from hubo_arm.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    out = capsys.readouterr().out
    assert stop.value.code == 0
    assert out.startswith(f"hubo-arm {metadata.version('hubo-arm')} (pin ")
    assert f"numpy {metadata.version('numpy')}" in out
    assert main(["info", "--quiet"]) == 0  # accepted like every subcommand's
