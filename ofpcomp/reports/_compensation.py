"""Deviation reports: figures (PNG, headless), ``summary.json`` and a self-contained HTML page.

Three paths are compared per program (paper Fig. 14-16): the *theoretical* one (the targets),
the *predicted actual* one without compensation (nominal joints through the identified robot)
and the *compensated* one. Per point the deviation is split the way a grinder feels it (see
:mod:`ofpcomp.compensation._deviation`): norm, normal (along the tool axis: depth of cut) and tangential
(across it: misplacement on the surface). Everything is shown in the path's own (user) frame.

Where things live: the matplotlib figures (:func:`figure_paths_3d`, :func:`figure_along_path`,
:func:`figure_histograms`, :func:`figure_mesh`), their style (:data:`STYLE`, :data:`COLORS`) and
:class:`Series` are in :mod:`ofpcomp.reports._figures` and re-exported here; this module holds the
summaries (``summary.json``), the HTML page and the compensate / check reports that put them
together. Figures are drawn with the Agg canvas in one style and everything is written without
timestamps, so the same inputs give the same bytes. :func:`write_html_report` is generic
(headings, paragraphs, tables, embedded PNG) and used by every command that takes
``--report DIR``.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ofpcomp.compensation import DEFAULT_TOLERANCE_MM
from ofpcomp.compensation import Deviation, index_runs, worst_points
from ofpcomp.compensation import readback_figures
from ofpcomp.base import InputError, atomic_open, chunks
from ofpcomp.reports._model import model_parts, model_summary
from ofpcomp.reports._figures import (COLORS, MAX_DRAWN, STYLE, Series, arc_length,
    decimation_note, envelope, figure_along_path, figure_histograms, figure_mesh,
    figure_paths_3d, magnification)
from ofpcomp.paths import FEED

__all__ = [
    "STYLE", "COLORS", "MAX_DRAWN", "Series", "in_user_frame", "magnification", "arc_length",
    "envelope", "decimation_note",
    "figure_paths_3d", "figure_along_path", "figure_histograms", "figure_mesh", "file_digest",
    "to_jsonable", "write_json", "issue_dicts", "LISTED_POINTS", "POINT_LISTS", "Table", "Section", "write_html_report",
    "stats_table", "compensation_summary", "check_summary", "ReportFiles",
    "write_compensation_report", "write_check_report",
]


def in_user_frame(dev: Deviation, base_T_user: np.ndarray) -> Deviation:
    """The same deviation with its vectors turned from the base into the user frame."""
    R = np.asarray(base_T_user, float)[:3, :3]
    return Deviation(dev.vector @ R, dev.norm, dev.normal, dev.tangential, dev.angle_deg)


# ------------------------------------------------------------------------------------ summary
def file_digest(path: str | os.PathLike) -> dict:
    """``{"file": path as given, "sha256": hex digest}`` of a file."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    return {"file": os.fspath(path), "sha256": hashlib.sha256(data).hexdigest()}


def to_jsonable(x):
    """numpy scalars and arrays to plain floats, ints and lists; non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    return x


def write_json(path: str | os.PathLike, data: dict) -> Path:
    """Write ``data`` as indented JSON atomically; same data, same bytes."""
    text = json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n"
    with atomic_open(path) as f:
        f.write(text)
    return Path(path)


#: most points one list of ``summary.json`` holds (docs/architecture.md "Report folder"): of
#: more points beyond the tolerance the worst ones, of an issue's the first; the complete lists
#: are in :data:`POINT_LISTS` then (a 1,000,000-point path all beyond the tolerance listed every
#: index: 17 MB of JSON)
LISTED_POINTS = 1000
#: the file beside ``summary.json`` with the complete lists it cut: ``list,first,last`` rows, the
#: runs of consecutive 0-based indices (inclusive) of each list named by its key in the summary
POINT_LISTS = "points.csv"


def issue_dicts(issues, allowed=()) -> list[dict]:
    """Issues as ``{"kind", "blocking", "allowed", "count", "indices" (0-based, the first
    :data:`LISTED_POINTS`), "indices_complete", "message"}``."""
    allowed_ids = {id(i) for i in allowed}
    out = []
    for i in issues:
        idx = np.asarray(i.indices, int)
        out.append({"kind": i.kind, "blocking": bool(i.blocking), "allowed": id(i) in allowed_ids,
                    "count": int(len(idx)), "indices": idx[:LISTED_POINTS].tolist(),
                    "indices_complete": len(idx) <= LISTED_POINTS, "message": i.describe()})
    return out


def _cut_lists(lists: dict) -> dict:
    """The lists (name -> 0-based indices) a summary cuts (longer than :data:`LISTED_POINTS`)."""
    return {k: np.asarray(v, int) for k, v in lists.items() if len(v) > LISTED_POINTS}


def _issue_lists(issues) -> dict:
    return {f"issues[{j}].indices": i.indices for j, i in enumerate(issues)}


def write_point_lists(path: str | os.PathLike, lists: dict) -> Path:
    """:data:`POINT_LISTS`: ``list,first,last`` (inclusive) runs of each list (name ->
    ascending point numbers: the 0-based indices of a compensate / check summary, the 1-based
    points of a batch input's), atomically; same lists, same bytes."""
    rows = ["list,first,last"]
    for name, idx in lists.items():
        rows += [f"{name},{a},{b}" for a, b in index_runs(idx).tolist()]
    with atomic_open(path) as f:
        f.write("\n".join(rows) + "\n")
    return Path(path)


# --------------------------------------------------------------------------------------- html
@dataclass
class Table:
    """A table of a report: header cells, rows of cells (numbers are formatted), a caption."""

    header: list[str]
    rows: list[list]
    caption: str = ""


@dataclass
class Section:
    """One part of a report: a ``heading``, plain-text ``paragraphs`` (escaped), ``tables``, then
    ``figures`` as ``(png path, caption)`` pairs embedded as base64."""

    heading: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str | os.PathLike, str]] = field(default_factory=list)


_CSS = """body{font-family:system-ui,sans-serif;max-width:72em;margin:2em auto;padding:0 1em;
color:#222;line-height:1.4}h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;
margin-top:1.6em}table{border-collapse:collapse;margin:.8em 0}th,td{border:1px solid #ccc;
padding:.25em .6em;text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{
text-align:left}caption{caption-side:bottom;font-size:.85em;color:#555;padding-top:.3em}
figure{margin:1em 0}img{max-width:100%}figcaption{font-size:.85em;color:#555}"""


def _cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "-" if not np.isfinite(v) else f"{float(v):.4g}"
    return html.escape(str(v))


def write_html_report(directory: str | os.PathLike, title: str, sections: list[Section],
                      filename: str = "report.html") -> Path:
    """Write ``directory/filename`` (folder created if missing): a self-contained HTML page
    titled ``title`` with ``sections`` in order, figures embedded as base64 PNG. The write is
    atomic and carries no timestamp (same inputs, same bytes). Returns the file's path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for sec in sections:
        parts.append(f"<h2>{html.escape(sec.heading)}</h2>")
        parts += [f"<p>{html.escape(p)}</p>" for p in sec.paragraphs]
        for t in sec.tables:
            parts.append("<table>")
            if t.caption:
                parts.append(f"<caption>{html.escape(t.caption)}</caption>")
            rows = [[f"<th>{html.escape(str(h))}</th>" for h in t.header]]
            rows += [[f"<td>{_cell(c)}</td>" for c in row] for row in t.rows]
            parts += ["<tr>" + "".join(r) + "</tr>" for r in rows]
            parts.append("</table>")
        for png, caption in sec.figures:
            data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
            parts.append(f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,'
                         f'{data}"><figcaption>{html.escape(caption)}</figcaption></figure>')
    parts.append("</body></html>")
    path = out / filename
    with atomic_open(path) as f:
        f.write("\n".join(parts) + "\n")
    return path


def stats_table(rows: list[tuple[str, Deviation]], tolerance_mm: float | None = None) -> Table:
    """Deviation statistics, one row per path (mm, deg)."""
    header = ["path", "mean (mm)", "median (mm)", "p95 (mm)", "max (mm)", "normal max (mm)",
              "tangential max (mm)", "angle max (deg)"]
    if tolerance_mm is not None:
        header.append(f"points > {tolerance_mm:g} mm")
    body = []
    for label, dev in rows:
        s = dev.stats(tolerance_mm, listed=0)
        r = [label, s["mean_mm"], s["median_mm"], s["p95_mm"], s["max_mm"], s["normal_max_mm"],
             s["tangential_max_mm"], s["angle_max_deg"]]
        if tolerance_mm is not None:
            r.append(s["beyond_tolerance_count"])
        body.append(r)
    return Table(header, body)


# ------------------------------------------------------------------- compensate and check reports
def _path_info(path) -> dict:
    return {"file": path.source, "name": path.name, "points": len(path)}


def _cell_info(cell) -> dict:
    return {"robot": cell.robot, "uframe_xyzwpr": cell.uframe_xyzwpr,
            "uframe_number": cell.uframe_number, "utool_xyzwpr": cell.utool_xyzwpr,
            "utool_number": cell.utool_number}


def compensation_summary(job, checked=None, *, tolerance_mm: float = DEFAULT_TOLERANCE_MM,
                         calibration: str | os.PathLike | None = None) -> dict:
    """Machine-readable figures of a compensation job (and of the program written from it).

    Parameters
    ----------
    job
        :class:`ofpcomp.compensation._pipeline.CompensationJob`.
    checked
        :class:`ofpcomp.compensation._pipeline.CheckedProgram` or None (nothing written).
    tolerance_mm
        Tolerance the points beyond are counted against.
    calibration
        Calibration file used (its SHA-256 is recorded), None for the nominal robot.
    """
    tol = float(tolerance_mm)
    comp = job.compensation
    res_mm = float(np.max(comp.position_residual)) if len(comp.q) else 0.0
    res_deg = float(np.rad2deg(np.max(comp.rotation_residual))) if len(comp.q) else 0.0
    out = {
        "schema": "ofpcomp.compensate/1",
        "path": _path_info(job.path),
        "robot": job.robot.name,
        "cell": _cell_info(job.cell),
        "calibration": file_digest(calibration) if calibration is not None else None,
        "points": len(job.path),
        "branch": job.nominal.label,
        "tool_rotation_deg": float(job.nominal.tool_rotation_deg),
        "solver": comp.solver,
        "tolerance_mm": tol,
        "deviation": {"uncompensated": job.uncompensated.stats(tol, LISTED_POINTS),
                      "compensated": job.compensated.stats(tol, LISTED_POINTS)},
        "residual": {"position_max_mm": res_mm, "rotation_max_deg": res_deg},
        "rounding": None,
        "program": None,
        "issues": issue_dicts(job.issues, checked.allowed if checked is not None else ()),
        "warnings": [*job.path.warnings, *job.warnings],
        **model_summary(getattr(job, "model", "geometric"), getattr(job, "selection", None),
                        getattr(job, "residual_region", None)),
        "point_lists": POINT_LISTS if compensation_point_lists(job, tol) else None,
    }
    if checked is not None:
        w = checked.written
        out["rounding"] = {"decimals": int(w.decimals), **readback_figures(checked)}
        out["program"] = {
            "format": w.fmt, "name": w.name, "files": [os.fspath(p) for p in w.paths],
            "line_counts": list(w.line_counts), "programs": list(w.programs),
            "points_per_program": list(w.points_per_program), "warnings": list(w.warnings)}
    return out


def compensation_point_lists(job, tolerance_mm: float) -> dict:
    """The lists of :func:`compensation_summary` it cuts: name -> every 0-based index."""
    return _cut_lists({f"deviation.{k}.beyond_tolerance":
                       np.flatnonzero(getattr(job, k).norm > tolerance_mm)
                       for k in ("uncompensated", "compensated")} | _issue_lists(job.issues))


def check_point_lists(result) -> dict:
    """The lists of :func:`check_summary` it cuts: name -> every 0-based index."""
    return _cut_lists({"beyond_tolerance": result.beyond} | _issue_lists(result.issues))


def check_summary(result, *, calibration: str | os.PathLike | None = None) -> dict:
    """Machine-readable figures of a misplacement check (:class:`ofpcomp.compensation._check.CheckResult`).

    ``deviation`` holds mean, median, p95, max, normal_max and tangential_max (mm);
    ``beyond_tolerance`` the 0-based indices of the points beyond the tolerance (at most
    :data:`LISTED_POINTS`, the worst; ``beyond_tolerance_complete`` says whether all).
    """
    prog, nominal = result.program, result.nominal
    full = result.deviation.stats()
    return {
        "schema": "ofpcomp.check/1",
        "path": _path_info(result.path),
        "checked": result.source,
        "program": None if prog is None else {
            "file": os.fspath(prog.files[0]), "format": prog.fmt, "name": prog.name,
            "points": len(prog.joints_deg), "skip_first": result.skipped[0],
            "skip_last": result.skipped[1], "uframe": prog.uframe, "utool": prog.utool},
        "robot": result.robot.name,
        "cell": _cell_info(result.cell),
        "calibration": file_digest(calibration) if calibration is not None else None,
        "branch": nominal.label if nominal is not None else None,
        "tool_rotation_deg": float(nominal.tool_rotation_deg) if nominal is not None else None,
        "tolerance_mm": float(result.tolerance_mm),
        "within_tolerance": bool(result.within_tolerance),
        "deviation": {k: full[k] for k in ("mean_mm", "median_mm", "p95_mm", "max_mm",
                                           "normal_max_mm", "tangential_max_mm")},
        "deviation_detail": {k: v for k, v in full.items() if k != "points"},
        "axis_tilt_max_deg": result.figures()["axis_tilt_max_deg"],
        "index_base": 0,
        "beyond_tolerance_count": int(len(result.beyond)),
        "beyond_tolerance": worst_points(result.beyond, result.deviation.norm[result.beyond],
                                         LISTED_POINTS).tolist(),
        "beyond_tolerance_complete": len(result.beyond) <= LISTED_POINTS,
        "issues": issue_dicts(result.issues),
        "warnings": [*result.path.warnings, *result.warnings],
        **model_summary(result.model, result.selection, result.residual_region),
        **({} if result.uncertainty is None else {"uncertainty": {
            **result.uncertainty.stats(), "leaves_out": list(result.uncertainty.leaves_out),
            "components_mean_mm": dict(result.uncertainty.components)}}),
        "point_lists": POINT_LISTS if check_point_lists(result) else None,
    }


@dataclass
class ReportFiles:
    """What a report wrote: ``summary.json``, ``report.html`` and the PNG figures."""

    summary: Path
    html: Path
    figures: list[Path]


def _figures(out: Path, theoretical, series, tolerance_mm, mesh, title,
             progress=None, uncertainty=None, feed=None) -> list[tuple[Path, str]]:
    jobs = [(figure_paths_3d, (theoretical, series, out / "paths_3d.png", title),
             "Theoretical and reached paths, true scale and with magnified deviations."),
            (figure_along_path,
             (theoretical, series, out / "deviation_along_path.png", tolerance_mm,
              "Deviation along the path", uncertainty),
             "Deviation along the path: norm, along the tool axis (normal) and across it "
             "(tangential)."),
            (figure_histograms, (series, out / "deviation_histograms.png", tolerance_mm),
             "Distribution of the deviation norm.")]
    if mesh is not None:
        jobs.append((figure_mesh, (mesh, theoretical, series, out / "deviation_on_mesh.png",
                                   "Deviation on the blade", feed),
                     "The blade with the grinding (feed) points coloured by the deviation: "
                     + ", ".join(s.label for s in series) + "."))
    note = decimation_note(len(theoretical))
    if note:  # said under every figure but the histograms, which count every point
        jobs = [(f, a, c if f is figure_histograms else f"{c} {note[0].upper()}{note[1:]}; the "
                 "statistics use every point.") for f, a, c in jobs]
    figs = []
    for k, (func, args, caption) in enumerate(jobs):
        figs.append((func(*args), caption))
        if progress is not None:
            progress(k + 1, len(jobs))
    return figs


def _user_positions(base_T_user: np.ndarray, base_T_tcp: np.ndarray) -> np.ndarray:
    """(n, 3) mm, the positions of (n, 4, 4) base-frame poses in the user frame, chunk by chunk
    (no whole-path pose product; each pose as in one)."""
    user_T_base = np.linalg.inv(base_T_user)
    out = np.empty((len(base_T_tcp), 3))
    for sl in chunks(len(base_T_tcp)):
        out[sl] = (user_T_base[None] @ base_T_tcp[sl])[:, :3, 3]
    return out


def feed_points(path) -> np.ndarray | None:
    """(n,) bool, the grinding points of a tool path (None when it does not say)."""
    return None if path.kind is None else np.asarray(path.kind) == FEED


def _uncertainty_row(u, tolerance_mm=None) -> list:
    """Stats-table row of a :class:`ofpcomp.calibration._uncertainty.TcpUncertainty` (its sigmas, mm)."""
    s = u.stats()
    row = ["calibration uncertainty (1 sigma)", s["mean_mm"], s["median_mm"], s["p95_mm"],
           s["max_mm"], s["normal_max_mm"], s["tangential_max_mm"], "-"]
    return row + (["-"] if tolerance_mm is not None else [])


def model_section(out, model: str, selection, region, positions, what: str = "path point"):
    """(section, figure paths): the calibrated model, its choice and a residual model's region
    (:func:`ofpcomp.reports._model.model_parts`)."""
    paras, table, figs = model_parts(out, model, selection, region, positions, what)
    return (Section("Calibrated model", paras, [Table(*table)] if table else [], figs),
            [p for p, _ in figs])


def _issue_section(issues) -> Section:
    return Section("Issues", [i.describe() for i in issues]
                   or ["No joint-limit, reach, singularity or continuity issue."])


def write_compensation_report(directory: str | os.PathLike, job, checked=None, *,
                              tolerance_mm: float = DEFAULT_TOLERANCE_MM,
                              calibration: str | os.PathLike | None = None, mesh=None,
                              summary: bool = True, progress=None,
                              uncertainty=None, truth: dict | None = None) -> ReportFiles:
    """Figures, ``summary.json`` and ``report.html`` of a compensation into ``directory``.

    Parameters
    ----------
    job, checked
        :class:`ofpcomp.compensation._pipeline.CompensationJob` and, if a program was written, its
        :class:`ofpcomp.compensation._pipeline.CheckedProgram`.
    tolerance_mm
        Tolerance the points beyond are counted against.
    calibration
        The calibration file used (recorded with its SHA-256).
    mesh
        Optional :class:`trimesh.Trimesh` of the blade in the user frame (adds the
        deviation-on-the-blade figure).
    summary
        Write ``summary.json`` (False: leave a caller's own summary in place).
    progress
        ``progress(done, total)`` after each figure.
    uncertainty
        :class:`ofpcomp.calibration._uncertainty.TcpUncertainty` of the compensated path (from
        :func:`ofpcomp.calibration._uncertainty.path_uncertainty`; default the job's own): a row of the table, the ``uncertainty``
        figures of ``summary.json`` and the 2-sigma curves of the along-path figure.
    truth
        A simulation's verdict: label -> :class:`~ofpcomp.compensation.Deviation` (user frame)
        of programs run on the TRUE robot (``ofpcomp demo``): rows of the table first, and
        ``summary.json`` ``true_robot``.
    """
    unc = uncertainty if uncertainty is not None else getattr(job, "uncertainty", None)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    doc = compensation_summary(job, checked, tolerance_mm=tolerance_mm, calibration=calibration)
    if unc is not None:
        doc["uncertainty"] = {**unc.stats(), "leaves_out": list(unc.leaves_out),
                              "components_mean_mm": dict(unc.components)}
    if truth:
        doc["true_robot"] = {k: d.stats(tolerance_mm) for k, d in truth.items()}
    theo = _user_positions(job.cell.base_T_user, job.base_T_tcp)
    base_T_user = job.cell.base_T_user
    series = [Series("predicted, uncompensated", in_user_frame(job.uncompensated, base_T_user),
                     COLORS["uncompensated"]),
              Series("compensated", in_user_frame(job.compensated, base_T_user),
                     COLORS["compensated"])]
    figs = _figures(out, theo, series, tolerance_mm, mesh, job.path.name or "path", progress,
                    unc, feed_points(job.path))
    doc["figures"] = [p.name for p, _ in figs]
    cal = doc["calibration"]
    overview = [f"Path {job.path.name or job.path.source or ''}: {len(job.path)} points; robot "
                f"{job.robot.name}, branch {job.nominal.label}, tool rotation "
                f"{job.nominal.tool_rotation_deg:g} deg, solver {job.compensation.solver}.",
                f"Calibration {cal['file']} (SHA-256 {cal['sha256'][:16]}...)." if cal else
                "No calibration: the nominal robot; nothing is compensated."]
    table = stats_table([*((f"TRUE robot: {k}", d) for k, d in (truth or {}).items()),
                         ("predicted, uncompensated", job.uncompensated),
                         ("compensated (identified model)", job.compensated)], tolerance_mm)
    if unc is not None:
        table.rows.append(_uncertainty_row(unc, tolerance_mm))
        if unc.leaves_out:
            overview.append("The uncertainty leaves out: " + ", ".join(unc.leaves_out) + ".")
    if truth:
        overview.append("Simulated cell: the TRUE robot rows run the programs as written on the "
                        "simulated real robot, fixture and tool - the figure that matters for "
                        "the part; the identified-model rows are what the calibration predicts.")
    sections = [Section("Overview", overview),
                Section("Deviation from the theoretical path", tables=[table])]
    pngs = []
    if cal is not None:  # the calibrated model, its choice and (residual) the path's region
        section, pngs = model_section(out, job.model, job.selection, job.residual_region, theo)
        sections.append(section)
        doc["figures"] += [p.name for p in pngs]
    if checked is not None:
        r = doc["rounding"]
        sections.append(Section("Program", [
            f"{checked.written.fmt}: {', '.join(doc['program']['files'])} "
            f"({sum(checked.written.line_counts)} lines, {r['decimals']} decimals).",
            f"Rounding of the written {'poses' if r['positions'] == 'cartesian' else 'joints'}"
            f": max {r['max_mm']:.3g} mm (32-bit float controller: {r['float32_max_mm']:.3g} "
            "mm).",
            *([] if r["positions"] != "cartesian" else [
                "Cartesian positions read back, turned into joints by the controller's nominal "
                "IK of their written configuration (frames from the "
                f"{' / '.join(r['frames'])}) and run through the identified model: max "
                f"{r['path_max_mm']:.3g} mm and {r['path_angle_max_deg']:.3g} deg from the "
                "theoretical path; real TCP speed within "
                f"{100 * r['speed_error_max']:.3g} % of the CAM feed."]),
            *checked.written.warnings]))
    sections += [_issue_section(job.issues), Section("Figures", figures=figs)]
    html_path = write_html_report(out, f"Compensation report: {job.path.name or 'path'}",
                                  sections)
    if summary and doc["point_lists"]:
        write_point_lists(out / POINT_LISTS, compensation_point_lists(job, tolerance_mm))
    summary_path = write_json(out / "summary.json", doc) if summary else out / "summary.json"
    return ReportFiles(summary_path, html_path, [p for p, _ in figs] + pngs)


def write_check_report(directory: str | os.PathLike, result, *,
                       calibration: str | os.PathLike | None = None, mesh=None,
                       progress=None) -> ReportFiles:
    """Figures, ``summary.json`` and ``report.html`` of a misplacement check into ``directory``
    (``result``: :class:`ofpcomp.compensation._check.CheckResult`; other parameters as
    :func:`write_compensation_report`)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    summary = check_summary(result, calibration=calibration)
    label = "program" if result.program is not None else "predicted, uncompensated"
    series = [Series(label, result.deviation,
                     COLORS["program"] if result.program is not None else COLORS["uncompensated"])]
    theo = result.target_positions()
    name = result.path.name or "path"
    figs = _figures(out, theo, series, result.tolerance_mm, mesh, name, progress,
                    result.uncertainty, feed_points(result.path))
    summary["figures"] = [p.name for p, _ in figs]
    verdict = "within" if result.within_tolerance else "BEYOND"
    beyond = result.beyond
    listed = ", ".join(str(i + 1) for i in beyond[:20]) + (" ..." if len(beyond) > 20 else "")
    paras = [f"Checked {result.source} against {name} ({len(result.path)} points) on the "
             f"identified {result.robot.name}: {verdict} tolerance {result.tolerance_mm:g} mm.",
             f"{len(beyond)} point(s) beyond tolerance" + (f": {listed}" if len(beyond) else "")
             + " (1-based point numbers).", *result.warnings]
    table = stats_table([(label, result.deviation)], result.tolerance_mm)
    if result.uncertainty is not None:
        table.rows.append(_uncertainty_row(result.uncertainty, result.tolerance_mm))
    sections, pngs = [Section("Verdict", paras, tables=[table])], []
    if calibration is not None:  # the calibrated model, its choice and the points' region
        section, pngs = model_section(out, result.model, result.selection,
                                      result.residual_region, theo, "checked point")
        sections.append(section)
        summary["figures"] += [p.name for p in pngs]
    sections += [_issue_section(result.issues), Section("Figures", figures=figs)]
    html_path = write_html_report(out, f"Misplacement check: {name}", sections)
    if summary["point_lists"]:
        write_point_lists(out / POINT_LISTS, check_point_lists(result))
    return ReportFiles(write_json(out / "summary.json", summary), html_path,
                       [p for p, _ in figs] + pngs)
