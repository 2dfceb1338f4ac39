"""The pipeline's stage table: the steps in order, what each needs, and the files they write.

``pipeline`` runs the steps of ``STEPS``; ``report`` reads the files of ``LAYOUT`` and trusts
a file only when the step that writes it (``FILE_STEP``) finished in the same run. Both
import this module; it imports neither.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

# Stage files, relative to the output folder.
LAYOUT: dict[str, str] = {
    "trajectory": "excite/traj.json",
    "table3": "excite/table3.json",
    "validation_trajectory": "excite/validation_traj.json",
    "excite_plots": "excite",
    "excitation_data": "measure/excitation.csv",
    "validation_data": "measure/validation.csv",
    "params": "identify/params.json",
    "physical_params": "identify/physical.json",
    "fit_report": "validate/fit/report.json",
    "fit_plots": "validate/fit",
    "validation_report": "validate/report.json",
    "validation_plots": "validate",
    "control_identified": "control/identified",
    "control_zero": "control/zero",
    "control_comparison_plot": "control/torque_comparison.png",
    "control_tracking_comparison_plot": "control/tracking_error_comparison.png",
    "export": "export/identified.urdf",
    "view_excitation": "view/excitation.html",
    "view_control": "view/control.html",
    "manifest": "pipeline.json",
    "report_md": "report.md",
    "report_html": "report.html",
}


@dataclass(frozen=True)
class Step:
    """One step of the pipeline: its name, the files it writes (``LAYOUT`` keys), the steps
    whose files it reads, and whether the run stops when it fails."""

    name: str
    writes: tuple[str, ...]
    needs: tuple[str, ...] = ()
    required: bool = True


STEPS: tuple[Step, ...] = (
    Step("excite", ("trajectory", "excite_plots")),
    Step("table3", ("table3",), required=False),
    Step("validation_trajectory", ("validation_trajectory",)),
    Step("measure_excitation", ("excitation_data",), needs=("excite",)),
    Step("measure_validation", ("validation_data",), needs=("validation_trajectory",)),
    Step("identify", ("params",), needs=("measure_excitation",)),
    Step("identify_physical", ("physical_params",), needs=("measure_excitation",),
         required=False),
    Step("validate_fit", ("fit_report", "fit_plots"), needs=("identify", "measure_excitation")),
    Step("validate", ("validation_report", "validation_plots"),
         needs=("identify", "measure_validation")),
    Step("control_identified", ("control_identified",), needs=("identify",), required=False),
    Step("control_zero", ("control_zero",), needs=("identify",), required=False),
    Step("control_comparison", ("control_comparison_plot", "control_tracking_comparison_plot"),
         needs=("control_identified", "control_zero"), required=False),
    Step("export", ("export",), needs=("identify_physical",), required=False),
    Step("view", ("view_excitation", "view_control"), needs=("excite",), required=False),
)

STEP_NAMES: tuple[str, ...] = tuple(step.name for step in STEPS)

# The step whose status must be "done" for each file of the layout to be reported: the
# file of a failed or skipped step may be left over from an earlier run.
FILE_STEP: dict[str, str] = {key: step.name for step in STEPS for key in step.writes}


def stage_path(out_dir: str | os.PathLike, key: str) -> Path:
    """The file or folder of ``key`` (see ``LAYOUT``) under ``out_dir``."""
    return Path(out_dir) / LAYOUT[key]


def step(name: str) -> Step:
    """The step called ``name``."""
    for candidate in STEPS:
        if candidate.name == name:
            return candidate
    raise KeyError(name)
