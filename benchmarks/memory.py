"""Peak memory and time of a large path, one stage of the job per run, each size in its own
fresh process so the peak RSS is that size's alone.

Prints one JSON object::

    python benchmarks/memory.py [--points 10000 100000 1000000] [--stage compensate|check|report]
        [--program fanuc-ls|kuka-krl|abb-rapid|csv] [--cell NAME] [--path strip|demo]
        [--seed S] [--covariance] [--repeat N]

For every size a CSV path of that many points is written by the parent, outside the
measurement: a back-and-forth over a base path (``n // 20000`` sweeps, linear between its
points), and one stage is measured in a child process.

The cell (``--cell``, a bundled cell: :func:`ofpcomp.compensation.bundled_cells`) is by default
the one a user of the format writes for: ``abb-rapid`` the ABB IRB 6640 cell
(``abb_irb6640_185_280``), ``kuka-krl`` the KUKA KR 120 cell (``kuka_kr120r2500pro``),
``fanuc-ls`` and ``csv`` the FANUC M-710iC/50 cell (``default``). ``--cell default`` measures any
format in the FANUC cell, as the figures before the option did (a KRL or RAPID program written
for a FANUC arm with ``any_brand``). The deviations are the paper's Table 2 in the default cell
(:func:`ofpcomp.measurements.paper_truth`) and, for the other robots, seeded random ones
(:func:`ofpcomp.measurements.random_truth` with ``numpy.random.default_rng(--seed)``, default 0:
+-1 mm, +-0.005 rad). The base path (``--path``) is ``strip`` in the default cell
(:func:`ofpcomp.demo.edge_strip`, 200 points over user z 10..170 mm: the figures before the
option) and ``demo`` elsewhere (the cutting points of ``ofpcomp demo``'s rotor 37 leading-edge
APT path, 213 points 0.25 mm apart, which every bundled cell reaches in one arm configuration:
tests/test_brands.py; the strip is out of the ABB arm's J3 limit and reached by the KUKA arm
only over its back). Both are in the cell's user frame (the blade's frame, on the fixture). Each
result gives the job's ``blocking`` hazards (empty: the path is compensated and written without
``allow``) and the range of the compensated joints (``joints_min_deg`` / ``joints_max_deg``,
controller degrees: one arm configuration).

- ``compensate`` (default): the path read with :func:`ofpcomp.paths.read`, compensated with
  :func:`ofpcomp.compensation.compensate_path` and written in the ``--program`` format
  (default FANUC ``.LS``) by :func:`ofpcomp.compensation.write_checked_program` (write, read
  back, rounding through the identified model; a Cartesian KRL / RAPID program through the
  controller's IK of its written configuration, the read-back proof);
- ``check``: the program of that job (written by an unmeasured child first) checked against its
  path by :func:`ofpcomp.compensation.check_program` (``ofpcomp check PATH --program P``): the
  path and the program read, the program's joints through the identified model, the hazards;
- ``report``: ``compensate`` plus :func:`ofpcomp.reports.write_compensation_report` (the
  ``--report`` folder: figures, ``summary.json``, ``report.html``; ``report_s`` is its share and
  ``report_bytes`` the folder's size).

``--covariance``: the calibration is a calibration file with a parameter covariance and a joint
compliance block (``ofpcomp simulate --compliance`` + ``ofpcomp calibrate --compliance --model
compliance``, made once by the parent), so the TCP uncertainty along the path
(:func:`ofpcomp.calibration.chain_uncertainty`, a (n, 6, k) parameter Jacobian) and the compliant
model (``loaded(q)``) run at every point (simulated for the cell's robot, which needs a
``[mass]`` table: the default and ur10 cells; the ABB and KUKA robot files have none).

``peak_rss_mb`` is the child's ``ru_maxrss`` (``getrusage(RUSAGE_CHILDREN)`` of a fresh child per
run, the high-water mark of its resident set, interpreter and imports included), ``wall_s`` the
child's wall time for the stage (imports excluded), ``cpu_s`` its CPU time (imports included).
``load_avg`` is the machine's 1-minute load when the run started: the machines are shared, so a
wall time under load is an upper bound and the CPU time is the figure to compare. With
``--repeat N`` every size runs N times and the medians are given besides the runs. Issue 15 asks
<= 1000 MB and <= 25 s at 1,000,000 points.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
t0, c0 = time.perf_counter(), time.process_time()
from ofpcomp import paths
from ofpcomp.compensation import (check_program, compensate_path, load_cell, program_spec,
                                  write_checked_program)
from ofpcomp.calibration import load_calibration
from ofpcomp.measurements import paper_truth
from ofpcomp.model import Geometry, load_robot
stage, src, out, fmt, cal, cell_name, seed = sys.argv[1:8]
cell = load_cell(cell_name)
robot = load_robot(cell.robot)
if cal != "-":
    calibration = load_calibration(cal, robot)
elif cell_name == "default":
    calibration = Geometry(paper_truth().dh)
else:
    import numpy as np
    from ofpcomp.measurements import random_truth
    calibration = Geometry(random_truth(robot, np.random.default_rng(int(seed))).dh)
if stage == "report":
    from ofpcomp.reports import write_compensation_report
t1 = time.perf_counter()
tp = paths.read(src)
res = {"points": len(tp)}
if stage == "check":
    chk = check_program(robot, tp, cell, calibration, out, any_brand=True)
    res.update(blocking=[i.kind for i in chk.blocking], max_mm=chk.figures()["max_mm"],
               sigma_max_mm=None if chk.uncertainty is None else float(chk.uncertainty.sigma_mm.max()))
else:
    job = compensate_path(robot, tp, cell, calibration)
    cp = write_checked_program(job, fmt, out, spec=program_spec(job, name="big", fmt=fmt), allow=True,
                               any_brand=True)
    J = job.controller_joints_deg
    res.update(files=len(cp.written.paths), blocking=[i.kind for i in job.blocking],
               joints_min_deg=[round(float(v), 1) for v in J.min(0)],
               joints_max_deg=[round(float(v), 1) for v in J.max(0)],
               sigma_max_mm=None if job.uncertainty is None else float(job.uncertainty.sigma_mm.max()))
    if stage == "report":
        t3 = time.perf_counter()
        folder = os.path.join(os.path.dirname(out), "report")
        write_compensation_report(folder, job, cp)
        res.update(report_s=time.perf_counter() - t3, report_bytes=sum(
            os.path.getsize(os.path.join(folder, f)) for f in os.listdir(folder)))
t2 = time.perf_counter()
res.update(wall_s=t2 - t1, cpu_s=time.process_time() - c0, import_s=t1 - t0)
print(json.dumps(res))
"""


def base_path(name: str):
    """The path swept back and forth: ``strip`` (:func:`ofpcomp.demo.edge_strip`, 200 points,
    user z 10..170 mm, tool axes near user -x; reached in the default cell only) or ``demo``
    (the cutting points of ``ofpcomp demo``'s rotor 37 leading-edge APT path, 213 points, 0.25 mm
    apart; reached in every bundled cell, tests/test_brands.py)."""
    sys.path.insert(0, str(ROOT))
    from ofpcomp import paths
    from ofpcomp.demo import demo_path_file, edge_strip

    if name == "strip":
        return edge_strip(200, name="BIG")
    apt = paths.read(demo_path_file())
    return apt.select(~apt.is_rapid)


def write_path(n: int, path: Path, base_name: str = "strip") -> None:
    import numpy as np

    base = base_path(base_name)
    # a long back-and-forth over the base path: smooth, reachable, n points
    s = np.linspace(0.0, 1.0, n)
    u = np.abs(((s * max(1, n // 20000)) % 2.0) - 1.0) * (len(base) - 1)
    i = np.minimum(u.astype(int), len(base) - 2)
    w = (u - i)[:, None]
    P = base.positions[i] * (1 - w) + base.positions[i + 1] * w
    A = base.axes[i] * (1 - w) + base.axes[i + 1] * w
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    rows = np.column_stack([P, A])
    with open(path, "w") as f:
        f.write("x,y,z,i,j,k\n")
        np.savetxt(f, rows, fmt="%.6f", delimiter=",")


def write_calibration(tmp: Path, robot: str) -> Path:
    """A calibration file with a covariance and a compliance block (simulated cell, 0.02 mm)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for args in (["simulate", str(tmp / "sim"), "--compliance", "--seed", "1", "--noise-mm",
                  "0.02", "--robot", robot],
                 ["calibrate", str(tmp / "sim" / "measurements_cal.csv"), "-o",
                  str(tmp / "cal.json"), "--compliance", "--model", "compliance"]):
        r = subprocess.run([sys.executable, "-m", "ofpcomp", *args], env=env,
                           capture_output=True, text=True)
        if r.returncode:  # e.g. a robot without a [mass] table has no compliance to simulate
            sys.exit(f"--covariance: ofpcomp {args[0]} failed: "
                     f"{(r.stderr.strip().splitlines() or [''])[-1]}")
    return tmp / "cal.json"


SUFFIX = {"fanuc-ls": ".LS", "kuka-krl": ".src", "abb-rapid": ".mod", "csv": ".csv"}


def _child(stage: str, src: Path, out: Path, fmt: str, cal: str, cell: str,
           seed: int) -> tuple[dict | None, str]:
    """Run one stage in a fresh child: (result with its peak RSS, or None; stderr's last line)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    load = os.getloadavg()[0]
    # a wrapper child per run: RUSAGE_CHILDREN of the wrapper is this run's child alone
    wrap = ("import json, resource, subprocess, sys; r = subprocess.run(sys.argv[1:], "
            "capture_output=True, text=True); print(json.dumps({'rc': r.returncode, "
            "'out': r.stdout, 'err': r.stderr, 'peak_kb': "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))")
    r = subprocess.run([sys.executable, "-c", wrap, sys.executable, "-c", CHILD, stage, str(src),
                        str(out), fmt, cal, cell, str(seed)], capture_output=True, text=True,
                       env=env)
    w = json.loads(r.stdout)
    if w["rc"] != 0:
        return None, (w["err"].strip().splitlines() or [""])[-1]
    res = json.loads(w["out"].strip().splitlines()[-1])
    res.update(peak_rss_mb=round(w["peak_kb"] / 1024.0, 1), load_avg=round(load, 2))
    return res, ""


def run(n: int, tmp: Path, stage: str, fmt: str, cal: str, repeat: int, cell: str = "default",
        seed: int = 0, base: str = "strip") -> dict:
    src = tmp / f"path_{n}.csv"
    write_path(n, src, base)
    out = tmp / f"out_{n}"
    out.mkdir()
    program = out / f"BIG{SUFFIX[fmt]}"
    if stage == "check":  # the program to check, written outside the measurement
        done, err = _child("compensate", src, program, fmt, cal, cell, seed)
        if done is None:
            return {"points": n, "error": err}
    runs = []
    for _ in range(repeat):
        res, err = _child(stage, src, program, fmt, cal, cell, seed)
        if res is None:
            return {"points": n, "error": err}
        runs.append(res)
    if repeat == 1:
        return runs[0]
    med = {k: statistics.median(r[k] for r in runs) for k in
           ("peak_rss_mb", "wall_s", "cpu_s", "load_avg", "report_s") if k in runs[0]}
    return {"points": n, "median": med, "runs": runs}


#: the cell a user of each format writes for (``--cell`` default): the robot of that brand
CELL_OF_FORMAT = {"fanuc-ls": "default", "csv": "default", "kuka-krl": "kuka_kr120r2500pro",
                  "abb-rapid": "abb_irb6640_185_280"}


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from ofpcomp.compensation import bundled_cells, load_cell

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--stage", choices=("compensate", "check", "report"), default="compensate",
                    help="what is measured (default compensate)")
    ap.add_argument("--program", choices=sorted(SUFFIX), default="fanuc-ls",
                    help="program format written (default fanuc-ls)")
    ap.add_argument("--cell", choices=bundled_cells(), default=None,
                    help="bundled cell (default: the format's own, see CELL_OF_FORMAT)")
    ap.add_argument("--path", choices=("strip", "demo"), default=None,
                    help="path swept (default: strip in the default cell, demo elsewhere)")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the random deviations of a cell other than default")
    ap.add_argument("--covariance", action="store_true",
                    help="a calibration file with a covariance and a compliance block")
    ap.add_argument("--repeat", type=int, default=1, help="runs per size (medians given)")
    args = ap.parse_args()
    cell = args.cell or CELL_OF_FORMAT[args.program]
    truth = "paper" if cell == "default" else f"random seed {args.seed}"
    base = args.path or ("strip" if cell == "default" else "demo")
    with tempfile.TemporaryDirectory() as d:
        cal = (str(write_calibration(Path(d), load_cell(cell).robot)) if args.covariance
               else "-")
        rows = [run(n, Path(d), args.stage, args.program, cal, max(1, args.repeat), cell,
                    args.seed, base) for n in sorted(args.points)]
    print(json.dumps({"benchmark": "memory", "stage": args.stage, "program": args.program,
                      "cell": cell, "path": base, "deviations": "calibration file" if args.covariance
                      else truth, "covariance": args.covariance,
                      "limit": {"peak_rss_mb": 1000, "wall_s": 25, "points": 1_000_000},
                      "cpu_count": os.cpu_count(), "results": rows}, indent=1))


if __name__ == "__main__":
    main()
