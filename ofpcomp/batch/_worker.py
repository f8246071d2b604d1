"""Batch compensation, the worker side: one input read, compensated and written into staging.

:mod:`ofpcomp.batch._batch` orchestrates (input resolution, program names, manifest and ``resume``,
input order, ``summary.csv``/``summary.json``); this module is what runs in each worker
process, and in the batch's own process when an input is redone under another name:

* :func:`init_worker` (the process-pool initializer) loads the robot, cell and calibration
  once per process into a :class:`Worker`; :func:`run_task` runs one :class:`Task`.
* :meth:`Worker.run` reads the tool path, compensates it, writes the program files into the
  task's staging folder and returns a plain, picklable result dict (never raises: a bad input
  is a result with status ``failed`` or ``refused`` and the message, cleaned of staging and
  machine paths).
* :meth:`Worker._report` writes the per-input ``reports/NAME/summary.json`` (and, with
  figures, the full report) into the same staging folder.

Nothing here touches the output folder: the orchestrator moves staged files into it in input
order, so the bytes do not depend on the number of workers. The helpers both sides share
(:func:`sha256_file`, the status and folder names) live here so that this module never imports
:mod:`ofpcomp.batch._batch` (the arrow runs one way: orchestration -> worker).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ofpcomp.compensation import Cell
from ofpcomp.base import write_text
from ofpcomp.base import InputError, SafetyError
from ofpcomp.model import load_robot
from ofpcomp import paths as toolpath
from ofpcomp.compensation import (OutsideResidualError, compensate_path, program_spec,
                                  readback_figures, write_checked_program)
from ofpcomp.reports import LISTED_POINTS, POINT_LISTS, write_compensation_report, write_point_lists

SUMMARY_JSON = "summary.json"
REPORTS = "reports"
OK, REFUSED, FAILED = "ok", "refused", "failed"


# ---------------------------------------------------------------------------------- files
def sha256_file(path: Path) -> str:
    """SHA-256 of a regular file (a FIFO or device raises OSError at once: it would block)."""
    import stat

    if not stat.S_ISREG(os.stat(path).st_mode):
        raise OSError(f"{path} is not a regular file")
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()



# ---------------------------------------------------------------------------------- workers
class Task(NamedTuple):
    index: int
    source: str  # resolved input path
    display: str
    name: str
    stage: str  # folder the outputs are written into


@dataclass
class Settings:
    robot: str
    cell: Cell
    deviations: object  # a Calibration (its compliance and residual models used), Geometry, None
    fmt: str
    allow_unsafe: bool
    max_lines: int | None
    figures: bool
    calibration_file: str | None = None  # for the full report, as given
    any_brand: bool = False  # a controller format of another brand, checked up front
    positions: str | None = None  # joint | cartesian; None: the format's default
    allow_outside_residual: bool = False  # as compensate's flag: else such an input is refused


class Worker:
    """Robot, cell and calibration loaded once; :meth:`run` does one input."""

    def __init__(self, settings: Settings) -> None:
        self.s = settings
        self.robot = load_robot(settings.robot)

    def run(self, task: Task) -> dict:
        """Read, compensate and write one input into ``task.stage``; never raises."""

        s, out, stage = self.s, failed_result(task.index, task.name, ""), Path(task.stage)

        def clean(msg) -> str:  # no temporary or machine paths in what users keep
            return str(msg).replace(str(stage) + os.sep, "").replace(task.source, task.display)

        job = cp = None
        try:
            try:
                out["input_sha256"] = sha256_file(Path(task.source))
            except OSError as exc:
                raise InputError("file not found" if isinstance(exc, FileNotFoundError) else
                                 f"cannot read: {exc.strerror}", file=task.source) from None
            path = toolpath.read(task.source)
            out["points"] = len(path)
            if not len(path):
                raise InputError("the tool path holds no points", file=task.source)
            path.source = task.display
            try:
                job = compensate_path(self.robot, path, s.cell, s.deviations,
                                      observability=False,  # checked once for the batch
                                      allow_outside_residual=s.allow_outside_residual)
            except OutsideResidualError as exc:  # refused like an unsafe program, not a failure
                out["status"], out["error"] = REFUSED, clean(exc)
                return out
            out["before"], out["after"] = job.uncompensated.stats(), job.compensated.stats()
            out["warnings"] += [clean(w) for w in [*path.warnings, *job.warnings]]
            out["warnings"] += [i.describe() for i in job.issues if not i.blocking]
            spec = program_spec(job, name=task.name, fmt=s.fmt,
                                **({} if s.max_lines is None else {"max_lines": s.max_lines}))
            stage.mkdir(parents=True, exist_ok=True)
            try:
                cp = write_checked_program(job, s.fmt, stage, spec=spec, allow=s.allow_unsafe,
                                           any_brand=s.any_brand, positions=s.positions)
            except SafetyError as exc:
                out["status"], out["error"] = REFUSED, clean(exc)
            else:
                out["status"], out["rounding"] = OK, {**cp.rounding.stats(),
                                                      **readback_figures(cp)}
                out["files"] = [p.name for p in cp.written.paths]
                out["warnings"] += [f"written anyway: {i.describe()}" for i in cp.allowed]
                out["warnings"] += [clean(w) for w in cp.written.warnings]
        except InputError as exc:
            out["error"] = clean(exc)
        except Exception as exc:  # noqa: BLE001 - one bad file never stops the others
            out["error"] = clean(f"internal error ({type(exc).__name__}): {exc}")
        if job is not None:
            try:
                out["report"] = self._report(task, job, cp, out)
            except Exception as exc:  # noqa: BLE001
                out["warnings"].append(clean(f"report not written ({type(exc).__name__}): {exc}"))
        return out

    def _report(self, task: Task, job, cp, out: dict) -> str:
        """``reports/NAME/summary.json`` in the stage (and report.html with figures)."""
        folder = Path(task.stage) / REPORTS / task.name
        folder.mkdir(parents=True, exist_ok=True)
        doc = {
            "schema": "ofpcomp.batch-input/1", "input": task.display,
            "input_sha256": out["input_sha256"], "program": task.name, "format": self.s.fmt,
            "status": out["status"], "points": out["points"], "outputs": out["files"],
            "branch": job.nominal.label, "tool_rotation_deg": float(job.nominal.tool_rotation_deg),
            "deviation": {"before": out["before"], "after": out["after"],
                          "rounding": out["rounding"]},
            "issues": [_issue_dict(i) for i in job.issues],
            "warnings": out["warnings"], "error": out["error"], "figures": [],
            "model": job.model, "point_lists": None,
        }
        cut = {f"issues[{j}].points": np.asarray(i.indices, np.int64) + 1
               for j, i in enumerate(job.issues) if len(i.indices) > LISTED_POINTS}
        if cut:  # the complete lists of the points a bounded list cut (1-based runs)
            write_point_lists(folder / POINT_LISTS, cut)
            doc["point_lists"] = POINT_LISTS
        region = job.residual_region
        if region is not None:  # how far the path lies from the residual model's poses
            doc["residual_region"] = region.to_dict()
        if self.s.figures:
            if cp is not None:  # the report names the program files, not their staging place
                cp = replace(cp, written=replace(cp.written, paths=[Path(p.name) for p in
                                                                    cp.written.paths]))
            files = write_compensation_report(directory=folder, job=job, checked=cp,
                                              summary=False, calibration=self.s.calibration_file)
            doc["figures"] = [f.name for f in [files.html, *files.figures]]
        write_text(folder / SUMMARY_JSON, json.dumps(doc, indent=1, sort_keys=True) + "\n")
        out["report_files"] = [f"{REPORTS}/{task.name}/{f}" for f in
                               [*doc["figures"], *([POINT_LISTS] if cut else [])]]
        return f"{REPORTS}/{task.name}/{SUMMARY_JSON}"


def _issue_dict(issue) -> dict:
    """An issue of ``reports/NAME/summary.json``: its 1-based ``points`` bounded like every
    report's lists (the first :data:`~ofpcomp.reports.LISTED_POINTS`; ``count`` how many,
    ``points_complete`` whether all; the complete list in :data:`~ofpcomp.reports.POINT_LISTS`
    when cut: docs/architecture.md "Report folder")."""
    idx = np.asarray(issue.indices, np.int64)
    return {"kind": issue.kind, "blocking": issue.blocking, "message": issue.message,
            "count": int(len(idx)), "points": (idx[:LISTED_POINTS] + 1).tolist(),
            "points_complete": bool(len(idx) <= LISTED_POINTS)}


_WORKER: Worker | None = None


def failed_result(index: int, name: str, error: str) -> dict:
    return {"index": index, "name": name, "points": None, "status": FAILED, "before": None,
            "after": None, "rounding": None, "warnings": [], "error": error, "files": [],
            "report": "", "input_sha256": ""}


def _end_with_parent() -> None:
    """Linux: the kernel sends this worker SIGKILL when the batch process dies (kill -9
    included), so no worker outlives its batch (prctl PR_SET_PDEATHSIG, prctl(2))."""
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def init_worker(settings: Settings, parent: int | None = None) -> None:
    import os
    import signal

    global _WORKER
    _end_with_parent()
    if parent is not None and os.getppid() != parent:  # the parent died before the prctl
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _WORKER = Worker(settings)


def run_task(task: Task) -> dict:
    return _WORKER.run(task)
