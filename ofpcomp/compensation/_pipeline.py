"""The main job: a CAM path in, a compensated robot program out, with every figure checked.

:func:`compensate_path` runs targets -> nominal IK -> compensation -> predicted deviations;
:func:`write_checked_program` writes the program, reads it back and runs the joints *as written*
through the identified model, so the rounding error reported is the one the robot will see.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ofpcomp.compensation._cartesian import (CartesianProof, cartesian_targets, check_speed,
                                             linear_move_speeds, read_back_cartesian,
                                             speed_ratio)
from ofpcomp.compensation._cell import Cell
from ofpcomp.compensation._compensate import (Compensation, PathIK, PathIssue, compensate_compliant,
                                              compensate_joints, nominal_path)
from ofpcomp.compensation._deviation import Deviation, fk_deviation, fk_deviations
from ofpcomp.compensation._residual import (Reached, compensate_residual, harmonics_region,
                                           residual_region)
from ofpcomp.base import POLICY, InputError, SafetyError, chunks, release_freed_memory
from ofpcomp.model import Chain
from ofpcomp.model import Geometry
from ofpcomp.post import ProgramSpec, WrittenProgram, read_program, write_program
from ofpcomp.model import RobotModel, check_brand
from ofpcomp.paths import RAPID, ToolPath
from ofpcomp.base import matrix_to_xyzwpr
from ofpcomp.calibration import (chain_uncertainty, describe_unobservable, observer,
                                 unobservable)

#: the rounding error a written program may add (mm): what the issue asks of every post
ROUNDING_TOLERANCE_MM = POLICY.rounding_tolerance_mm
#: the tool orientation error (deg) the poses of a Cartesian program may add (issue 14)
ROUNDING_TOLERANCE_DEG = 1e-3


@dataclass
class CompensationJob:
    """Everything known about one compensated path.

    Attributes
    ----------
    path
        The input tool path.
    cell
        The cell used.
    base_T_tcp
        (n, 4, 4) theoretical targets in the robot base frame.
    nominal
        Nominal IK along the path (what an uncompensated program holds).
    compensation
        The compensated joints and their residuals.
    identified
        Geometry the compensation solved on (deviations + the cell's TCP).
    uncertainty
        Predicted standard deviation of the compensated TCP at every point, from the
        calibration's parameter covariance (None without one).
    uncompensated
        Deviation of the predicted actual path without compensation (nominal joints through the
        identified model) from the targets.
    compensated
        Deviation of the compensated joints through the identified model from the targets.
    """

    path: ToolPath
    cell: Cell
    robot: RobotModel
    base_T_tcp: np.ndarray
    nominal: PathIK
    compensation: Compensation
    identified: Geometry
    uncompensated: Deviation
    compensated: Deviation
    warnings: list[str] = field(default_factory=list)
    #: :class:`ofpcomp.calibration._uncertainty.TcpUncertainty` of the compensated TCP from the calibration's
    #: parameter covariance (None when the calibration carries none)
    uncertainty: object = None
    #: the calibration's joint compliance (``calibrate --compliance``), None without one
    compliance: object = None
    #: the calibrated model the deviations are predicted through (``Calibration.model_name``)
    model: str = "geometric"
    #: the calibration's residual model (``calibrate --model``), None without one
    residual: object = None
    #: :class:`ofpcomp.compensation._residual.ResidualRegion` of the path points, or None
    residual_region: object = None
    #: the calibration's ``model_selection`` block (how ``calibrate`` chose the model), or None
    selection: dict | None = None

    def fk_real(self, q: np.ndarray) -> np.ndarray:
        """(n, 4, 4) TCP poses of the identified robot at model joints ``q`` (n, 6), its sag
        and its residual correction included when the calibration has them."""
        return Reached(self.robot, self.identified, self.compliance, self.residual).fk(q)

    @property
    def issues(self) -> list[PathIssue]:
        """All hazards: nominal path and compensation."""
        return [*self.nominal.issues, *self.compensation.issues]

    @property
    def blocking(self) -> list[PathIssue]:
        """Hazards that stop a program from being written unless explicitly allowed."""
        return [i for i in self.issues if i.blocking]

    @property
    def controller_joints_deg(self) -> np.ndarray:
        """(n, 6) compensated joints in controller convention, degrees."""
        return np.rad2deg(self.robot.to_controller(self.compensation.q))

    def axes_base(self, rows: slice = slice(None)) -> np.ndarray:
        """(n, 3) tool axes in the robot base frame; ``rows``: of those points only (m, 3) - a
        chunk of :func:`ofpcomp.base.chunks` gives the rows of the whole to the bit
        (tests/test_cartesian_stream.py)."""
        return self.path.axes[rows] @ self.cell.base_T_user[:3, :3].T


class UnobservableError(InputError):
    """The compensated TCP or the workpiece frame depends on a direction the calibration could
    not identify (refused unless explicitly accepted)."""


def resolve_deviations(deviations) -> tuple[Geometry | None, list[str]]:
    """(geometry, warnings) from a Calibration, a Geometry or None."""
    if hasattr(deviations, "geometry"):  # a Calibration
        return deviations.geometry(), []
    return deviations, []


def chain_uncertainty_checked(robot: RobotModel, calibration, identified: Geometry,
                              q: np.ndarray, axes: np.ndarray, frames=None,
                              accept_unobservable: bool = False):
    """(uncertainty or None, warnings) of the compensated TCP at joints ``q`` (n, 6), after the
    observability check (:func:`ofpcomp.calibration.unobservable`).

    ``frames`` is a :class:`~ofpcomp.compensation._frames.MeasuredFrames` (or None: both frames
    given): it decides which calibration parameters the TCP's place on the part depends on.

    Raises
    ------
    UnobservableError
        The TCP depends on an unidentifiable direction and ``accept_unobservable`` is False;
        the message names the parameters and the remedy (``--uframe-points``,
        ``--utool-points``, ``--accept-unobservable``).
    """
    if calibration is None or not hasattr(calibration, "geometry"):
        return None, []
    uf = None if frames is None else frames.uframe
    ut = None if frames is None else frames.utool
    kw = dict(frame_measured=uf is not None,
              tool_sensitivity=None if ut is None else ut.sensitivity)
    # the observability check and the uncertainty from one pass of the chain Jacobian
    obs = observer(robot, calibration)
    unc = chain_uncertainty(robot, calibration, identified, q, workpiece=uf, axes=axes,
                            observe=obs, **kw)
    if unc is None and obs is not None:  # no covariance: the check's pass on its own
        blocking, weak = unobservable(robot, calibration, identified, q, **kw)
    else:
        blocking, weak = obs.result() if obs is not None else ([], [])
    warnings, leaves = [], []
    if weak:
        warnings.append(f"the calibration fixed {', '.join(weak)} (not resolved by its poses "
                        "at its noise) and the TCP feels them: the uncertainty leaves them out; "
                        "plan better-spread poses (ofpcomp plan-poses)")
        leaves += weak
    if blocking:
        text = describe_unobservable(blocking)
        if not accept_unobservable:
            raise UnobservableError(
                "the compensated TCP depends on directions the calibration could not identify: "
                f"{text} (or --accept-unobservable to go on without them)")
        warnings.append(f"accepted (--accept-unobservable): {text}; the TCP uncertainty "
                        "printed leaves these out")
        leaves += [b.name for b in blocking]
    if unc is not None:
        unc.leaves_out = leaves
        names = set((calibration.covariance or {}).get("names", ()))
        if uf is None and any(n.startswith("base_") for n in names):
            unc.leaves_out.append("workpiece frame (given, not measured)")
        if ut is None and any(n.startswith("target") for n in names):
            unc.leaves_out.append("tool frame (given on the flange, not measured)")
    return unc, warnings


def model_selection(calibration) -> dict | None:
    """A calibration's ``model_selection`` block (``calibrate --model``), None for a Geometry,
    the nominal robot or a calibration without one."""
    block = getattr(calibration, "extra", {}).get("model_selection")
    return block if isinstance(block, dict) else None


def compensate_path(robot: RobotModel, path: ToolPath, cell: Cell, deviations, *,
                    solver: str = "newton", seed: int = 0, progress=None, frames=None,
                    accept_unobservable: bool = False,
                    allow_outside_residual: bool = False,
                    observability: bool = True) -> CompensationJob:
    """Compensate a tool path for an identified robot.

    Parameters
    ----------
    robot
        Nominal robot.
    path
        Tool path in the cell's user frame.
    cell
        User frame, TCP and process settings.
    deviations
        A :class:`~ofpcomp.calibration._file.Calibration` (what it could not identify is checked
        against the TCP, :func:`chain_uncertainty_checked`) or an identified :class:`Geometry`; only the DH
        deviations are used (the TCP is the cell's, the base is the robot's own). ``None``: the
        nominal robot (compensation is then the identity).
    solver
        ``newton`` (default) or ``de`` (the paper's joint-offset DE).
    frames
        :class:`~ofpcomp.compensation._frames.MeasuredFrames`: the workpiece and/or tool frame
        measured by the tracker; they replace the cell's (``cell`` keeps the process settings).
    accept_unobservable
        Compensate although the TCP depends on a direction the calibration could not identify
        (otherwise :class:`UnobservableError`, see :func:`chain_uncertainty_checked`).

    allow_outside_residual
        Use a calibration's residual model at points beyond its region (otherwise InputError,
        :func:`~ofpcomp.compensation._residual.residual_region`); they are then a warning.
    observability
        False: neither the observability check nor the TCP uncertainty (``job.uncertainty``
        None) - for a caller that checked the calibration against the TCP once for many paths
        (``batch``: the dependence is structural); the calibration's models are used all the
        same.

    A calibration with a ``compliance`` block (``calibrate --compliance``) is compensated through
    the compliant model ``FK(q + dq(q))`` (:func:`compensate_compliant`), and
    the predicted paths before and after include the sag; one with a ``residual`` block
    (``calibrate --model``) also through its residual correction
    (:func:`~ofpcomp.compensation._residual.compensate_residual`).
    """
    compliance = (deviations.joint_model() if hasattr(deviations, "joint_model")
                  else None)
    calibration = deviations
    deviations, warnings = resolve_deviations(deviations)
    if frames is not None:
        cell = frames.apply(cell)
        warnings = [*warnings, *frames.warnings]
    program_speeds(path, cell)  # a feed the robot cannot run: refused before any work
    nominal, T = nominal_path(robot, path, cell)
    residual = calibration.residual_model() if hasattr(calibration, "residual_model") else None
    region = None
    if residual is not None:  # refused before the work: the model is not known there
        region, outside = residual_region(residual, nominal.q, allow_outside_residual,
                                          lines=path.source_line)
        warnings = [*warnings, *outside]
    warnings = [*warnings, *harmonics_region(calibration, nominal.q)]
    dh = np.zeros((5, 6)) if deviations is None else deviations.dh
    identified = Geometry(dh=dh, tool=cell.utool_geometry_rad)
    axes = path.axes @ cell.base_T_user[:3, :3].T
    # refuse before the work when the TCP is not tied to what the calibration knows
    few = slice(None, None, max(1, len(path) // 8))
    unc_warnings = chain_uncertainty_checked(robot, calibration, identified, nominal.q[few],
                                             axes[few], frames, accept_unobservable)[1] \
        if observability else []
    kw = dict(solver=solver, seed=seed, progress=progress)

    def solve(targets, seed_q):
        return (compensate_joints(robot, targets, seed_q, identified, **kw) if compliance is None
                else compensate_compliant(robot, targets, seed_q, identified, compliance, **kw))

    if compliance is None and residual is None:
        # the real robot is the identified chain: the solver's own poses give both deviations
        comp = compensate_joints(robot, T, nominal.q, identified, axes=axes, **kw)
    elif residual is None:  # the re-measured compliant poses give the deviation after
        comp = compensate_compliant(robot, T, nominal.q, identified, compliance, axes=axes, **kw)
    else:
        comp = compensate_residual(solve, robot, T, nominal.q, identified, residual, compliance)
    before, after = comp.deviations or (None, None)
    comp = replace(comp, deviations=None)
    real = Reached(robot, identified, compliance, residual)
    if before is None:
        before = fk_deviation(real, nominal.q, T, axes)
    if after is None:
        after = fk_deviation(real, comp.q, T, axes)
    job = CompensationJob(path, cell, robot, T, nominal, comp, identified, before, after,
                          [*warnings, *unc_warnings], compliance=compliance,
                          model=getattr(calibration, "model_name", "geometric"),
                          residual=residual, residual_region=region,
                          selection=model_selection(calibration))
    job.uncertainty = chain_uncertainty_checked(robot, calibration, identified, comp.q, axes,
                                                frames, True)[0] if observability else None
    return job


@dataclass
class CheckedProgram:
    """A written program and what its rounding costs through the identified model.

    Attributes
    ----------
    written
        What the post-processor wrote (a Cartesian program's poses, branches and turn windows
        as written are the arrays of the program read back: the same values).
    rounding
        Where the joints *as written* (read back from the file; of a Cartesian program the
        joints the controller's nominal IK gives for the positions read back in their written
        configuration) put the TCP, against the solved joints, through the identified model.
    rounding_float32
        The same for the values a 32-bit-float controller holds.
    allowed
        Blocking issues written anyway because the caller allowed them.
    warnings
        What else was allowed explicitly (a format of another robot brand).
    """

    written: WrittenProgram
    rounding: Deviation
    rounding_float32: Deviation
    allowed: list[PathIssue]
    warnings: tuple[str, ...] = ()
    #: ``"joint"`` or ``"cartesian"``: what the program's positions are
    positions: str = "joint"
    #: the Cartesian read-back proof (:class:`~ofpcomp.compensation._cartesian.CartesianProof`:
    #: joints of the written configuration, path deviation, real TCP speed / feed), None for
    #: joint programs
    proof: CartesianProof | None = None
    #: (n,) real TCP speed / CAM feed of a joint-position program whose moves are linear TCP
    #: moves (FANUC ``L`` to joint-representation P[]; NaN elsewhere), None if it has none
    speed_ratio: np.ndarray | None = None

    @property
    def speed_error_max(self) -> float | None:
        """Largest |real TCP speed / CAM feed - 1| over the judged cutting segments (None: the
        program's moves carry no TCP speed on a straight line)."""
        if self.proof is not None:
            return self.proof.speed_error_max
        if self.speed_ratio is None:
            return None
        r = self.speed_ratio[np.isfinite(self.speed_ratio)]
        return float(np.abs(r - 1.0).max()) if len(r) else 0.0


def program_speeds(path: ToolPath, cell: Cell) -> np.ndarray:
    """(n,) mm/s, the TCP speed of the move to each point: the path's feed where it has one, else
    the cell speed; rapid moves at four times the cell speed, at most the cell's
    ``max_tcp_speed_mm_s``.

    Raises
    ------
    InputError
        A feed above the cell's ``max_tcp_speed_mm_s`` (named by point, 1-based, and the path
        file's line): the robot cannot move the TCP that fast, and a program must not ask it to.
    """
    n = len(path.positions)
    speed = np.full(n, float(cell.speed_mm_s))
    if path.feed is not None:
        f = np.asarray(path.feed, float)
        speed = np.where(np.isfinite(f) & (f > 0), f, speed)
    rapid = np.zeros(n, bool) if path.kind is None else np.asarray(path.kind) == RAPID
    too_fast = ~rapid & ~(speed <= cell.max_tcp_speed_mm_s)
    if too_fast.any():
        i = int(np.flatnonzero(too_fast)[0])
        line = int(path.source_line[i]) if path.source_line is not None else 0
        raise InputError(f"point {i + 1}: feed {speed[i]:.6g} mm/s is above the cell's "
                         f"max_tcp_speed_mm_s {cell.max_tcp_speed_mm_s:g} "
                         f"({int(too_fast.sum())} points)", file=path.source,
                         line=line if line > 0 else None)
    return np.where(rapid, min(4.0 * cell.speed_mm_s, cell.max_tcp_speed_mm_s), speed)


#: formats that write the theoretical targets ``ProgramSpec.targets_xyzwpr`` (the csv
#: program's x,y,z,w,p,r columns, :mod:`ofpcomp.post._csv`); the others never read them
TARGET_FORMATS = ("csv",)


def program_spec(job: CompensationJob, name: str = "", comment: str = "", fmt: str | None = None,
                 **overrides) -> ProgramSpec:
    """Program settings from the cell and the path (speeds per point: the path's feed where it
    has one, else the cell speed; rapid moves at four times the cell speed).

    ``fmt``: the format the settings are for; the theoretical targets (an (n, 6) array) are
    only made for a format of :data:`TARGET_FORMATS` (None: for any)."""
    cell, path = job.cell, job.path
    speed = program_speeds(path, cell)
    xyzwpr = (matrix_to_xyzwpr(job.base_T_tcp, degrees=True)
              if fmt is None or fmt in TARGET_FORMATS else None)
    spec = ProgramSpec(name=name or path.name, comment=comment or path.name,
                       uframe=cell.uframe_number, utool=cell.utool_number, speed_mm_s=speed,
                       cnt=cell.cnt, targets_xyzwpr=xyzwpr,
                       pass_starts=None if path.kind is None else np.flatnonzero(
                           np.asarray(path.kind) == RAPID),
                       rapid=np.asarray(path.is_rapid, bool) if path.kind is not None else None)
    return replace(spec, **overrides)


#: formats whose joint-position programs move the TCP on straight lines at a TCP speed
#: (FANUC ``L P[i]`` with joint-representation P[]: the controller interpolates the TCP
#: linearly, docs/formats.md 1.3); KRL PTP and RAPID MoveAbsJ are axis moves
LINEAR_JOINT_FORMATS = frozenset({"fanuc-ls"})

#: what a format's program positions are unless told (issue 14): Cartesian LIN / MoveL programs
#: for KUKA and ABB (a PTP / MoveAbsJ joint program cannot hold the TCP at the CAM feed), FANUC
#: keeps joint-representation P[] with L moves, csv holds joints
DEFAULT_POSITIONS = {"fanuc-ls": "joint", "kuka-krl": "cartesian", "abb-rapid": "cartesian",
                     "csv": "joint"}


def resolve_positions(fmt: str, positions: str | None) -> str:
    """``"joint"`` or ``"cartesian"`` for format ``fmt`` (:data:`DEFAULT_POSITIONS` when None).

    Raises
    ------
    InputError
        An unknown value, or ``cartesian`` for ``csv``: a CSV program holds controller joints
        (and the theoretical targets as columns, which no controller runs), so it has no
        Cartesian positions of the controller's model to write.
    """
    if positions is None:
        return DEFAULT_POSITIONS.get(fmt, "joint")
    if positions not in ("joint", "cartesian"):
        raise InputError(f"--positions must be 'joint' or 'cartesian', got {positions!r}")
    if positions == "cartesian" and fmt == "csv":
        raise InputError("--positions cartesian: a csv program holds controller joints (its "
                         "x,y,z,w,p,r columns are the theoretical targets, not positions a "
                         "controller runs); Cartesian programs are fanuc-ls, kuka-krl and "
                         "abb-rapid")
    return positions


def write_checked_program(job: CompensationJob, fmt: str, out: str | os.PathLike, *,
                          spec: ProgramSpec | None = None, allow: bool = False,
                          any_brand: bool = False, positions: str | None = None) -> CheckedProgram:
    """Write the compensated program, refusing while blocking issues exist.

    Parameters
    ----------
    fmt
        Post-processor key (``fanuc-ls``, ``kuka-krl``, ``abb-rapid``, ``csv``).
    out
        Program file or folder.
    allow
        Write even with blocking issues (they are returned in ``allowed``).
    any_brand
        Write a controller format for a robot of another brand (:func:`check_brand`): the
        mismatch is then a warning of the written program.
    positions
        ``"joint"`` or ``"cartesian"`` (:func:`resolve_positions`; default by format). A
        Cartesian program holds the poses of :func:`~ofpcomp.compensation._cartesian.
        cartesian_targets` and is proven by :func:`~ofpcomp.compensation._cartesian.
        prove_cartesian` when read back.

    Raises
    ------
    SafetyError
        Blocking issues and ``allow`` is False, the rounding of the written values exceeds
        :data:`ROUNDING_TOLERANCE_MM` (or 0.001 deg for Cartesian poses), or a Cartesian program
        fails its proof (then nothing is left on disk).
    """
    positions = resolve_positions(fmt, positions)
    brand_warning = check_brand(job.robot, fmt, any_brand)
    blocking = job.blocking
    if blocking and not allow:
        raise SafetyError(
            "refusing to write the program: " + "; ".join(i.describe() for i in blocking)
            + " (--allow-unsafe, allow=True from Python, writes it anyway)"
        )
    release_freed_memory()  # the compensation's temporaries (a long path's: see the function)
    spec = spec or program_spec(job, fmt=fmt)
    feed = program_speeds(job.path, job.cell)
    if positions == "cartesian":
        spec = replace(spec, **cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s)
                       .spec_fields())
    elif fmt in LINEAR_JOINT_FORMATS and spec.motion == "linear":
        # L moves to joint positions: the controller runs its nominal TCP on straight lines
        # between them, so the feed needs the same segment correction as a Cartesian program
        spec = replace(spec, speed_mm_s=linear_move_speeds(job, feed,
                                                            job.cell.max_tcp_speed_mm_s))
    written = write_program(fmt, job.controller_joints_deg, spec, out)
    del spec  # a Cartesian program's whole-path poses are not needed for the read-back
    release_freed_memory()  # the writer's texts
    try:  # the program stays on disk only with its read-back check passed (even on Ctrl-C)
        return _read_back(job, fmt, written, blocking, brand_warning, feed)
    except BaseException:
        _remove(written.paths)
        raise


#: the Cartesian arrays of a :class:`~ofpcomp.post.WrittenProgram`
_WRITTEN_CARTESIAN = ("user_T_tcp", "branch", "joint_window_deg")


def _read_back(job: CompensationJob, fmt: str, written: WrittenProgram,
               blocking: list[PathIssue], brand_warning: str | None = None,
               feed: np.ndarray | None = None) -> CheckedProgram:
    """Read a written program back and measure its rounding through the identified model."""
    # a Cartesian program's poses, branches and windows as written are those the reader gives
    # back (the same values, tests/test_cartesian_krlrapid.py): the read program's are kept,
    # not two copies of a long program's through the read and the proof
    cartesian = [f for f in _WRITTEN_CARTESIAN if getattr(written, f) is not None]
    for f in cartesian:
        setattr(written, f, None)
    back = read_program(written.paths[0], fmt)
    release_freed_memory()  # the reader's lines and number texts
    for f in cartesian:
        setattr(written, f, getattr(back, f))
    if len(back.joints_deg) != len(job.compensation.q):
        raise SafetyError(f"the written program holds {len(back.joints_deg)} points, expected "
                          f"{len(job.compensation.q)}", file=written.paths[0])
    proof = ratio = None
    feed = feed if feed is not None else program_speeds(job.path, job.cell)
    # moves to or from a point with an allowed blocking issue (--allow-unsafe) are not judged
    # for speed: the compensation did not reach the path there, the issue says so already
    blocked = np.zeros(len(feed), bool)
    for issue in blocking:
        blocked[np.asarray(issue.indices, dtype=np.int64)] = True
    judged = ~(blocked | np.r_[False, blocked[:-1]])
    if back.cartesian.any():
        # the proof and the roundings in one pass, chunk by chunk (a Cartesian program's float32
        # joints are the controller's IK of its float32 poses, not the writer's)
        proof, rounding, rounding32 = read_back_cartesian(job, back, feed, judged)
        del back
    else:
        rounding, rounding32, ratio = _joint_read_back(job, fmt, written, back, feed, judged)
        del back  # the rest of a long program's read is let go
    worst = max(rounding.norm.max(), rounding32.norm.max()) if len(rounding.norm) else 0.0
    if worst > ROUNDING_TOLERANCE_MM:
        raise SafetyError(f"rounding of the written {'poses' if proof else 'joints'} costs "
                          f"{worst:.4g} mm (> {ROUNDING_TOLERANCE_MM} mm); use more decimals",
                          file=written.paths[0])
    if proof is not None:
        worst_deg = max(rounding.angle_deg.max(), rounding32.angle_deg.max())
        if worst_deg > ROUNDING_TOLERANCE_DEG:
            raise SafetyError(f"rounding of the written poses turns the tool by {worst_deg:.4g} "
                              f"deg (> {ROUNDING_TOLERANCE_DEG} deg); use more decimals",
                              file=written.paths[0])
    return CheckedProgram(written, rounding, rounding32, blocking,
                          () if brand_warning is None else (brand_warning,),
                          "cartesian" if proof is not None else "joint", proof, ratio)


def _joint_read_back(job: CompensationJob, fmt: str, written: WrittenProgram, back,
                     feed: np.ndarray, judged: np.ndarray):
    """(rounding, rounding_float32, speed ratio or None) of a joint-position program read back
    (:func:`_read_back`)."""
    chain = Chain(job.robot, job.identified)
    J, J32 = back.joints_deg, written.joints_float32_deg

    def to_model(J_deg):  # controller degrees -> model radians, chunk by chunk
        return job.robot.from_controller(np.deg2rad(np.asarray(J_deg, np.float64)))

    ratio = None
    linear = np.asarray(back.motion, dtype=str) == "L"
    if fmt in LINEAR_JOINT_FORMATS and linear.any():
        # L moves to joint positions: the controller's nominal TCP and the real one, by chunks
        p_prog, p_real = np.empty((len(J), 3)), np.empty((len(J), 3))
        nominal, flange_T_tcp = Chain(job.robot), job.cell.flange_T_tcp
        for s in chunks(len(J)):
            q = to_model(J[s])
            p_prog[s] = (nominal.fk(q) @ flange_T_tcp)[:, :3, 3]
            p_real[s] = job.fk_real(q)[:, :3, 3]
        ratio = speed_ratio(job, back, p_prog, p_real, feed)
        ratio[~(linear & judged)] = np.nan
        check_speed(job, back, ratio, feed, linear & judged)
        del p_prog, p_real
    # rounding: where the written joints put the TCP against where the solved joints put it
    # (the solved joints' poses computed once for both)
    return (*fk_deviations(chain, [J, J32], job.compensation.q, job.axes_base(), to_model),
            ratio)


def readback_figures(checked: CheckedProgram) -> dict:
    """The read-back figures of a written program (mm, deg, relative speed error): the rounding
    (joints, or Cartesian poses through the controller's IK, against the solved joints) and, for
    a Cartesian program, the identified robot's TCP against the theoretical path and its speed
    against the CAM feed (:class:`~ofpcomp.compensation._cartesian.CartesianProof`)."""
    r, r32 = checked.rounding.stats(), checked.rounding_float32.stats()
    out = {"positions": checked.positions, "mean_mm": r["mean_mm"], "max_mm": r["max_mm"],
           "angle_max_deg": r["angle_max_deg"], "float32_mean_mm": r32["mean_mm"],
           "float32_max_mm": r32["max_mm"], "float32_angle_max_deg": r32["angle_max_deg"]}
    if checked.speed_error_max is not None:
        out["speed_error_max"] = checked.speed_error_max
    p = checked.proof
    if p is not None:
        d = p.path.stats()
        out.update(path_max_mm=d["max_mm"], path_angle_max_deg=d["angle_max_deg"],
                   speed_error_max=p.speed_error_max,
                   joint_error_max_deg=float(p.joint_error_deg.max()) if len(p.joint_error_deg)
                   else 0.0, frames=list(p.frames))
    return out


def _remove(paths):
    for p in paths:
        Path(p).unlink(missing_ok=True)
