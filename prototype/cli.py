"""``prototype <command>``: a thin command-line layer over the API.

Commands: ``simulate``, ``check``, ``mesh``, ``cad``, ``rig``, ``jred``, ``optimize``, ``pareto``,
``cam export``, ``batch``, ``validate``, ``identify``, ``study``, ``size``, ``machine``, ``design``.

Output: results on stdout (``--json``: one JSON document instead of the
text; ``--quiet``: nothing but warnings and errors); progress and messages
on stderr through :mod:`logging` (:mod:`prototype.progress`: a bar on a
terminal, plain lines otherwise).

Exit status, one meaning per code on every command (:data:`EXIT_STATUS`):
0 done and acceptable; 1 done but not acceptable (an optimisation that did
not converge or is infeasible, a breached limit, a rejected check, a study
with an unconverged optimum, batch cases that failed, breached a limit or did
not converge; the outputs are written); 2 bad input, one line ``prototype:
error: ...`` on stderr and no traceback, checked before long work starts
(output folders are checked and created before a run, and removed again if
the run fails before writing anything); 130 interrupted; 141 the reader of
the output went away (``prototype check --json | head``: a quiet exit, like a
process ended by SIGPIPE).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import tempfile
from pathlib import Path

from .errors import PrototypeError, RigError

log = logging.getLogger(__name__)

#: exit status: done and acceptable
EXIT_OK = 0
#: exit status: done, outputs written, but not acceptable
EXIT_NOT_ACCEPTABLE = 1
#: exit status: bad input (one line on stderr, nothing run)
EXIT_BAD_INPUT = 2
#: exit status: interrupted (Ctrl-C, SIGINT)
EXIT_INTERRUPTED = 130
#: exit status when the reader of the output went away (128 + SIGPIPE, what a shell reports for ``yes | head``)
EXIT_BROKEN_PIPE = 141

#: the exit status table of ``--help`` (the epilog of every command) and the README
EXIT_STATUS = """exit status (every command):
  0    done and acceptable
  1    done but not acceptable, outputs written: an optimisation that did not converge or is
       infeasible, a breached limit, a rejected check, a study with an unconverged optimum,
       batch cases that failed, breached a limit or did not converge
  2    bad input: one line 'prototype: error: ...' on stderr, nothing run
  130  interrupted (Ctrl-C)
  141  the reader of the output went away (e.g. '| head'): a quiet exit"""


class _Formatter(argparse.HelpFormatter):
    """Wraps descriptions as usual, keeps text with line breaks (the exit status table) as written."""

    def _fill_text(self, text, width, indent):
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("epilog", EXIT_STATUS)
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, status 2, like every other input error
        self.exit(EXIT_BAD_INPUT, f"prototype: error: {message}\n")


def _add_output(p, json_help="print the result as one JSON document on stdout instead of text"):
    """``--quiet`` and ``--json``, on every command that prints results."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress, no text on stdout: only warnings and errors (on stderr); files are written")
    p.add_argument("--json", action="store_true", help=json_help)


def _say(args, text=""):
    """A line of the text result (stdout), unless ``--quiet`` or ``--json``."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        print(text)


def _print_json(doc):
    print(json.dumps(_json_ready(doc), indent=2, allow_nan=False))


def _result(args, doc):
    """The JSON result (stdout) with ``--json`` (also with ``--quiet``: asked for explicitly)."""
    if getattr(args, "json", False):
        _print_json(doc)


def _add_rig(p):
    p.add_argument("--rig", default="paper", help="bundled rig name ('prototype rig' lists them: paper, fourbar, press "
                                                  "...) or rig file path")


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0")
    return v


def _step(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0 [s]")
    return v


def _add_set(p):
    """``--set SECTION.KEY=VALUE`` (repeatable): rig changes validated like the rig file (see :func:`_apply_sets`)."""
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", dest="sets",
                   help="change a rig parameter for this run (repeatable), e.g. --set drive.capacitance=1e-3; "
                        "keys as listed by 'prototype rig NAME'; VALUE is a TOML value (a bare word is a string)")


def parse_set(text):
    """``"SECTION.KEY=VALUE"`` -> ``(key, value)``; VALUE as a TOML value, else a bare string.

    Raises
    ------
    RigError
        No ``=``, an empty key, or a VALUE that is more than one TOML value.
    """
    from .tomlfile import TOMLDecodeError, loads

    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise RigError(f"--set {text!r}: use SECTION.KEY=VALUE, e.g. --set drive.capacitance=1e-3")
    try:
        doc = loads("v = " + raw)
    except (TOMLDecodeError, RecursionError):
        return key, raw.strip()
    if set(doc) != {"v"}:
        raise RigError(f"--set {text!r}: VALUE must be one value (a number, true/false, a quoted string ...)")
    return key, doc["v"]


def _apply_sets(rig, sets):
    """The rig with the ``--set`` changes applied through :meth:`Rig.with_overrides` (same validation as the file)."""
    if not sets:
        return rig
    changes = dict(parse_set(text) for text in sets)
    try:
        return rig.with_overrides(changes)
    except RigError as exc:
        raise RigError(f"--set: {exc}") from None


def _load_rig(args):
    """The rig of ``args.rig`` with ``--set`` and ``--payload`` applied."""
    from .rig import load_rig

    rig = _apply_sets(load_rig(args.rig), getattr(args, "sets", None))
    if getattr(args, "payload", None) is not None:
        rig = rig.with_payload(args.payload)
    return rig


@contextlib.contextmanager
def output_folder(path, option="--out"):
    """Check and create an output folder before the work; remove it again if the work fails.

    A path that is a file, lies under a file or cannot be written is refused
    (:class:`PrototypeError`, one line) before anything runs. If the body
    raises and the folder was made here and is still empty, it is removed:
    a failed run leaves nothing behind.
    """
    out = Path(path)
    existed = out.exists()
    if existed and not out.is_dir():
        raise PrototypeError(f"{option} {str(out)!r}: exists and is not a folder")
    made = []
    if not existed:
        for parent in reversed([out, *out.parents]):
            if parent.exists() and not parent.is_dir():
                raise PrototypeError(f"{option} {str(out)!r}: cannot create the folder, {str(parent)!r} is a file")
        try:
            missing = [q for q in reversed([out, *out.parents]) if not q.exists()]
            out.mkdir(parents=True, exist_ok=True)
            made = missing
        except OSError as exc:
            raise PrototypeError(f"{option} {str(out)!r}: cannot create the folder ({exc.strerror})") from None
    try:
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        _remove_empty(made)
        raise PrototypeError(f"{option} {str(out)!r}: cannot write into the folder ({exc.strerror})") from None
    try:
        yield out
    except BaseException:
        _remove_empty(made)
        raise


def _remove_empty(folders):
    for q in reversed(folders):
        try:
            q.rmdir()
        except OSError:
            break


def check_output_file(path, option):
    """Refuse an output file path that cannot be written (a folder, under a file, no such folder)."""
    f = Path(path)
    if f.is_dir():
        raise PrototypeError(f"{option} {str(f)!r}: is a folder; give a file name")
    parent = f.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise PrototypeError(f"{option} {str(f)!r}: folder {str(parent)!r} {what}")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise PrototypeError(f"{option} {str(f)!r}: cannot write into {str(parent)!r} ({exc.strerror})") from None


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 1")
    return v


def _count(text):
    """An integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 0")
    return v


def _table_formats():
    from .motion.camtable import FORMATS

    return FORMATS


def _add_cad_parser(sub):
    p = sub.add_parser("cad", help="parts of a CAD assembly (STEP, glTF/GLB): names, volumes, repairs, mass properties")
    p.add_argument("assembly", metavar="ASSEMBLY", help="a .step/.stp (needs the [cad] extra), .glb or .gltf file")
    p.add_argument("--density", type=float, default=None, metavar="KG_M3",
                   help="density of every part [kg/m^3] (default 7850, steel)")
    p.add_argument("--units", choices=("mm", "m"), default=None,
                   help="take the file's numbers in this unit (default: the unit the file declares)")
    p.add_argument("--plane", default="x-y", metavar="PLANE",
                   help="motion plane: x-y, y-z, z-x or a normal vector NX,NY,NZ (default x-y)")
    p.add_argument("--tol-linear-mm", type=float, default=None, metavar="MM",
                   help="STEP tessellation: largest facet-to-surface distance [mm] (default 0.01)")
    p.add_argument("--tol-angular-deg", type=float, default=None, metavar="DEG",
                   help="STEP tessellation: largest angle between facets of a curved face [deg] (default 28.6)")
    _add_output(p)


def _cmd_cad(args):
    import math

    from . import cadasm

    plane = args.plane
    if "," in plane:
        try:
            plane = [float(v) for v in plane.split(",")]
        except ValueError:
            raise cadasm.CadError(f"--plane {args.plane!r}: a normal vector is three numbers NX,NY,NZ") from None
    plane = cadasm.motion_plane(plane)  # checked before the (long) load
    options = {}
    if args.tol_linear_mm is not None:
        options["tol_linear_m"] = args.tol_linear_mm * 1e-3
    if args.tol_angular_deg is not None:
        options["tol_angular_rad"] = math.radians(args.tol_angular_deg)
    density = cadasm.DEFAULT_DENSITY_KG_M3 if args.density is None else args.density
    cadasm._positive("--density", "density", density, "kg/m^3")
    assembly = cadasm.load_assembly(args.assembly, units=args.units, **options)
    report = cadasm.assembly_report(assembly, density=density, plane=plane)
    _result(args, report)
    _say(args, cadasm.format_assembly_report(report))
    open_parts = [entry["name"] for entry in report["parts"] if not entry["closed"]]
    if open_parts:
        log.warning(f"{len(open_parts)} part(s) not closed solids after repair: {', '.join(open_parts)}")
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def build_parser():
    from . import __version__

    parser = _Parser(prog="prototype", description="Virtual prototype of servo-actuated mechanisms (planar linkages "
                                                    "on an electronic cam): simulate, optimise, size, validate.")
    parser.add_argument("--version", action="version",
                        version=f"prototype {__version__} (distribution servo-cam-prototype)")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate cycles of a motion on a rig; writes summary, time series, figures")
    _add_rig(p)
    p.add_argument("--law", default="poly5", help="'poly5' (the rig's reference cycle) or a law.json file")
    p.add_argument("--payload", type=_positive_float, default=None, metavar="KG", help="payload mass [kg]")
    p.add_argument("--cycles", type=_positive_int, default=1)
    p.add_argument("--fidelity", choices=("multibody", "reduced"), default="multibody")
    p.add_argument("--step", type=_step, default=125e-6, help="mechanical step [s] (default 125e-6)")
    p.add_argument("--substeps", type=_positive_int, default=2, help="electrical sub-steps per step (default 2)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-stability-check", action="store_true",
                   help="simulate even if the linearised cascade check fails (it ignores friction damping)")
    _add_set(p)
    _add_output(p, "print the summary (summary.json) on stdout instead of text")
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("check", help="model check of a rig: mesh consistency, controller stability, time grid")
    p.add_argument("rig", nargs="?", default="paper")
    _add_output(p)
    p.add_argument("--step-responses", metavar="DIR", help="also plot each loop's closed-loop step response into DIR")
    _add_set(p)

    p = sub.add_parser("mesh", help="mass properties of a mesh file")
    p.add_argument("path")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mass", type=float, metavar="KG")
    g.add_argument("--density", type=float, metavar="KG_M3")
    p.add_argument("--units", default="m", help="units of the mesh coordinates: m or mm (default m)")
    p.add_argument("--about", type=float, nargs=3, metavar=("X", "Y", "Z"), help="also the inertia about this point [m]")
    _add_output(p)

    _add_cad_parser(sub)

    p = sub.add_parser("rig", help="list bundled rigs or show a rig's parameters (with units) and consistency report")
    p.add_argument("rig", nargs="?")
    p.add_argument("--from-cad", metavar="ASSEMBLY", default=None,
                   help="write a starting rig file for a CAD assembly (STEP, glTF/GLB) to --out")
    p.add_argument("--density", type=float, default=7850.0, metavar="KG_M3", help="with --from-cad: default density")
    p.add_argument("--out", metavar="RIG.toml", default=None, help="with --from-cad: the rig file to write")
    _add_output(p)

    p = sub.add_parser("jred", help="J_red and dJ_red/dtheta over the crank angle (CSV + figure)")
    _add_rig(p)
    _add_output(p)
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("study", help="run a study (prototype.studies: tables, CSV, figures); exit 1 if an optimum "
                                     "did not converge")
    p.add_argument("name", choices=STUDIES + ON_DEMAND + ("all",),
                   help=f"a study, or all (every one but {', '.join(ON_DEMAND)}, which take minutes)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--quick", action="store_true", help="small version (for tests and a first look)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="worker processes for studies that batch (and the global search's starts)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler for studies that batch")
    _add_output(p)

    p = sub.add_parser("optimize", help="SQP-optimise the free cam segments for a cost; verify on multibody")
    _add_rig(p)
    p.add_argument("--cost", default="energy", help="energy (default), peak_power, torque_rms or torque_peak")
    p.add_argument("--spline", default="cubic", help="cubic (default) or quintic breakpoint splines")
    p.add_argument("--breakpoints", type=int, default=10, metavar="N", help="subintervals per free segment, > 3 (default 10)")
    p.add_argument("--fidelity", choices=("multibody", "reduced"), default="reduced",
                   help="fidelity of the optimisation (default reduced); polish and verification use multibody")
    p.add_argument("--starts", type=_positive_int, default=1, metavar="K", help="SLSQP starts: Poly5 + K-1 perturbed (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the multi-start perturbations (default 0)")
    p.add_argument("--cycle", type=int, default=0, help="cycle the cost is evaluated on (default 0: the first from rest)")
    p.add_argument("--max-iterations", type=_positive_int, default=100, help="SLSQP iterations per start (default 100)")
    p.add_argument("--polish-iterations", type=int, default=3,
                   help="multibody polish: rounds of the measured correction (exact gradients) or SLSQP iterations "
                        "(finite differences); default 3")
    p.add_argument("--gradients", choices=("exact", "finite-difference"), default="exact",
                   help="derivatives of the simulated outputs: exact (tangent-linear reduced model, default) or "
                        "finite-difference (central differences)")
    p.add_argument("--max-tracking-error-deg", type=float, default=None, metavar="DEG", help="eps_max [deg] (default: rig, 0.5)")
    p.add_argument("--max-torque", type=float, default=None, metavar="NM", help="tau_max [N m] (default: peak |tau_m| of Poly5)")
    p.add_argument("--max-speed", type=float, default=None, metavar="RAD_S", help="w_max [rad/s] (default: 3 x Poly5 peak)")
    p.add_argument("--max-acceleration", type=float, default=None, metavar="RAD_S2", help="alpha_max [rad/s^2] (default: 3 x Poly5 peak)")
    p.add_argument("--max-jerk", type=float, default=None, metavar="RAD_S3", help="jerk_max [rad/s^3] (default: 3 x Poly5 peak)")
    p.add_argument("--max-winding-temperature-c", type=float, default=None, metavar="DEGC",
                   help="steady winding temperature of the cost cycle <= DEGC (needs the motor's thermal data in "
                        "the rig's [motor]; default: not imposed)")
    p.add_argument("--ambient-c", type=float, default=None, metavar="DEGC",
                   help="ambient of --max-winding-temperature-c (default 40)")
    _add_output(p, "print the summary (summary.json) on stdout instead of text")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    _add_set(p)
    p.add_argument("--out", default="out/optimize", metavar="DIR", help="output folder (default out/optimize)")

    p = sub.add_parser("pareto", help="energy / peak-power Pareto front: energy minimised under peak-power caps, "
                                      "each point verified on multibody")
    _add_rig(p)
    p.add_argument("--points", type=_positive_int, default=10, metavar="N", help="caps of the sweep, 2 to 100 (default 10)")
    p.add_argument("--spline", default="cubic", help="cubic (default) or quintic breakpoint splines")
    p.add_argument("--breakpoints", type=int, default=10, metavar="N", help="subintervals per free segment, > 3 (default 10)")
    p.add_argument("--starts", type=_positive_int, default=3, metavar="K",
                   help="SLSQP starts of the peak-power optimum: Poly5 + K-1 perturbed (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed starts (default 0)")
    p.add_argument("--workers", type=_positive_int, default=1, metavar="N",
                   help="worker processes (the two optima, then the two chains side by side; default 1)")
    p.add_argument("--max-iterations", type=_positive_int, default=100, help="SLSQP iterations per solve (default 100)")
    p.add_argument("--max-tracking-error-deg", type=float, default=None, metavar="DEG", help="eps_max [deg] (default: rig, 0.5)")
    p.add_argument("--max-torque", type=float, default=None, metavar="NM", help="tau_max [N m] (default: peak |tau_m| of Poly5)")
    _add_output(p, "print pareto.json on stdout instead of the table")
    p.add_argument("--no-figures", action="store_true", help="skip the figure")
    _add_set(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")

    p = sub.add_parser("cam", help="cam tables for drives and PLCs (TwinCAT, SEW MOVI-C, Rockwell Logix, CSV)")
    cam_sub = p.add_subparsers(dest="cam_command", required=True, parser_class=_Parser)
    e = cam_sub.add_parser("export", help="write a law.json as a cam table a drive or PLC imports",
                           description="Write one cycle of a law.json as a cam table. Formats: generic (CSV "
                                       "master/slave, linear), xyva (CSV with derivatives, quintic), twincat "
                                       "(ARRAY OF MC_MotionFunctionPoint, Structured Text), sew (MOVI-C curve point "
                                       "table), rockwell (Logix CAM array, L5X). See docs/camtables.md.")
    e.add_argument("law", metavar="LAW.json", help="a law.json (prototype optimize / Cam.save)")
    e.add_argument("--format", default="generic", choices=_table_formats(), help="table format (default generic)")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--points", type=_positive_int, default=None, metavar="N", help="exactly N points")
    g.add_argument("--max-error-deg", type=_positive_float, default=None, metavar="E",
                   help="largest interpolation error [deg of the slave] (default 1e-3 linear, 1e-6 quintic tables)")
    g.add_argument("--max-error-mm", type=_positive_float, default=None, metavar="E",
                   help="largest interpolation error [mm] with --slave-unit mm (default 1e-3 linear, 1e-6 quintic)")
    e.add_argument("--equidistant", action="store_true", help="equally spaced master points")
    e.add_argument("--master-unit", choices=("deg", "counts"), default="deg", help="master unit (default deg)")
    e.add_argument("--slave-unit", choices=("deg", "mm", "counts"), default="deg",
                   help="slave unit (default deg; mm: slider travel from top dead centre, needs --rig)")
    e.add_argument("--counts-per-rev", type=float, default=None, metavar="N",
                   help="encoder counts per revolution, for the counts units")
    e.add_argument("--rig", default=None, help="rig whose kinematics give the slider travel (--slave-unit mm)")
    e.add_argument("--max-points", type=_positive_int, default=None, metavar="N",
                   help="largest number of points (default: the format's; sew 1024)")
    e.add_argument("--sew-separator", choices=("tab", "semicolon"), default="tab",
                   help="separator of the sew format (default tab)")
    e.add_argument("--tag-name", default="CamPoints", help="name of the CAM array tag (rockwell; default CamPoints)")
    _add_output(e, "print the export report as JSON")
    e.add_argument("--out", default=None, metavar="FILE",
                   help="output file (default: cam_<format>.<ext> next to LAW.json)")

    p = sub.add_parser("batch", help="run the cases of a batch file (local processes or Dask) into a resumable store")
    p.add_argument("batch_file", metavar="BATCH.toml", help="batch file (see README, 'Batch runs')")
    p.add_argument("--store", required=True, metavar="PATH.db", help="case store (SQLite; created if missing)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: one per core; 0: in this process); local Dask workers with --dask-local")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on the Dask cluster of this scheduler (tcp://host:8786)")
    g.add_argument("--dask-local", action="store_true", help="run on a local Dask cluster")
    p.add_argument("--export", default=None, metavar="CSV", help="write the batch's cases to this CSV (or .parquet) file")
    p.add_argument("--retry-failed", action="store_true", help="run the cases recorded as failed again")
    p.add_argument("--timeseries", action="store_true", help="also store every case's time series")
    _add_output(p, "print the batch report as JSON")
    p = sub.add_parser("validate", help="compare recorded traces with the simulation of the same run (errors, figures)")
    _add_rig(p)
    p.add_argument("--traces", required=True, nargs="+", metavar="MAP.toml", help="mapping file(s) of recorded traces")
    p.add_argument("--fidelity", choices=("multibody", "reduced"), default="multibody")
    p.add_argument("--no-figures", action="store_true", help="skip the overlay figures")
    _add_output(p, "print validation.json on stdout instead of text")
    p.add_argument("--out", required=True, metavar="DIR")

    p = sub.add_parser("identify", help="identify rig parameters from recorded traces; writes an identified rig file")
    _add_rig(p)
    p.add_argument("--traces", required=True, nargs="+", metavar="MAP.toml", help="mapping file(s) of recorded runs")
    p.add_argument("--params", required=True, metavar="LIST",
                   help="comma-separated parameters: short names (mu_s, v_s, mu_c, v_c, R_c, R_inv, K_igbt, P_li, "
                        "J_rotor, K_t, R ...) or rig keys (joints.guide.coulomb ...)")
    p.add_argument("--initial", default="", metavar="NAME=VALUE,...", help="start values instead of the rig's")
    p.add_argument("--bounds", default="", metavar="NAME=LO:HI,...", help="bounds (default: the rig's allowed range)")
    p.add_argument("--fidelity", choices=("multibody", "reduced"), default="reduced")
    p.add_argument("--no-fit-shift", action="store_true",
                   help="keep each run's motion start from the start rig (no refinement on the identified rig)")
    p.add_argument("--no-reweight", action="store_true",
                   help="weight by the noise level only (no weights from the residuals and their correlation)")
    p.add_argument("--max-evaluations", type=_positive_int, default=60, metavar="N",
                   help="iteration budget of each least-squares pass (default 60)")
    p.add_argument("--bootstrap", type=_count, default=2000, metavar="N",
                   help="block-bootstrap replicates for the standard errors (default 2000; 0: none)")
    p.add_argument("--sensitivity", choices=("standard", "all", "off"), default="standard",
                   help="effects of the fixed parameters on the result: motor, drive, friction, transmission "
                        "(standard), also the bodies' masses and inertias (all: about 2 s each and run), or none")
    p.add_argument("--no-figures", action="store_true", help="skip the overlay figures")
    _add_output(p, "print the identification (identification JSON) on stdout instead of text")
    p.add_argument("--out", required=True, metavar="DIR")
    from .sizing_cli import add_size_parser

    add_size_parser(sub)
    from .machine_cli import add_machine_parser

    add_machine_parser(sub)
    from .design_cli import add_design_parser

    add_design_parser(sub)
    return parser


# --------------------------------------------------------------------------- commands


def _cmd_simulate(args):
    from . import guards
    from .limitcheck import format_violations, limits_report
    from .motion.cam import Cam
    from .simulation import Simulation, cam_from_rig

    rig = _load_rig(args)
    cam = cam_from_rig(rig) if args.law == "poly5" else Cam.load(args.law)
    sim = Simulation(rig, cam, fidelity=args.fidelity, step=args.step, substeps=args.substeps,
                     check_stability=not args.no_stability_check)
    try:
        with output_folder(args.out) as out:
            guards.check_run(cam, args.cycles, sim.step, sim.substeps)  # refuse before the progress line
            if not args.no_stability_check:
                sim.assert_stable()
            log.info(f"simulating {args.cycles} cycle(s) of {cam.cycle_time:g} s on rig '{rig.name}' ({args.fidelity}) ...")
            result = sim.run(cycles=args.cycles)
    finally:
        sim.close()
    result.save(out)
    cam.save(out / "law.json")  # the law that ran: `prototype cam export DIR/law.json`, `simulate --law`
    summary = result.summary()
    summary.update(limits_report(result, rig))  # after Result.save: the same summary plus the limit check
    write_json(out / "summary.json", summary)
    if not args.no_figures:
        from . import plots

        plots.simulation_figures(result, out)
    _result(args, summary)
    _print_summary(args, summary)
    _say(args, f"wrote {out / 'summary.json'}, {out / 'timeseries.csv'}, law.json"
         + ("" if args.no_figures else " and figures"))
    if not summary["limits_ok"]:
        log.warning(f"limits breached on rig '{rig.name}': "
                    f"{format_violations(summary['limit_violations'])} (see limit_violations in summary.json)")
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def write_json(path, doc, indent=2):
    """Write plain JSON (numpy values as Python numbers, NaN and infinities as null, never ``NaN``)."""
    Path(path).write_text(json.dumps(_json_ready(doc), indent=indent, allow_nan=False) + "\n")


def _print_summary(args, s):
    def line(c, label):
        L = c["losses_J"]
        return (
            f"{label:>14s}: grid energy {c['grid_energy_J']:8.3f} J   peak grid power {c['peak_grid_power_W']:8.1f} W   "
            f"max tracking error {c['max_tracking_error_deg']:.3f} deg   max v_dc {c['max_dc_bus_voltage_V']:.1f} V   "
            f"ledger residual {c['ledger_residual_rel']:.1e}\n{'':16s}losses [J]: "
            + ", ".join(f"{k} {v:.3f}" for k, v in L.items())
        )

    _say(args, line(s, "first cycle"))
    if s["cycles"] > 1:
        _say(args, line(s["settled_cycle"], "last cycle"))


def _cmd_check(args):
    from . import guards
    from .rig import consistency_report, format_consistency_report
    from .simulation import Simulation

    rig = _load_rig(args)
    with contextlib.ExitStack() as stack:
        out = stack.enter_context(output_folder(args.step_responses, "--step-responses")) if args.step_responses \
            else None
        rows = consistency_report(rig)
        sim = Simulation(rig, fidelity="reduced")
        loops = sim.stability()
        grid = guards.cycle_grid(sim.cam.cycle_time, sim.step, sim.substeps, sim.cam.master_speed_rpm)
        stable = all(l.stable for l in loops)
        fits = grid["whole"] and grid["bytes_per_cycle"] <= guards.MAX_RUN_BYTES
        ok = stable and fits
        _result(args, {
            "rig": rig.name,
            "bodies": rows,
            "stability": [
                {"loop": l.loop, "stable": l.stable, "reason": l.reason, "worst_spectral_radius": l.worst,
                 "worst_inertia_kg_m2": l.worst_inertia, "inertias_kg_m2": l.inertias.tolist(),
                 "spectral_radius": l.spectral_radius.tolist()} for l in loops
            ],
            "stable": stable,
            "cycle_grid": {k: grid[k] for k in ("cycle_time_s", "step_s", "steps_per_cycle", "whole",
                                                "bytes_per_cycle", "message")},
            "ok": ok,
        })
        _say(args, format_consistency_report(rig, rows))
        _say(args)
        _say(args, f"Stability of the sampled cascade (linearised, J_red from {loops[0].inertias[0]:.4g} to "
                   f"{loops[0].inertias[-1]:.4g} kg m^2 along the reference cycle):")
        for l in loops:
            verdict = "stable" if l.stable else "UNSTABLE" + (f" ({l.reason})" if l.reason else "")
            _say(args, f"  {l.loop:9s} loop: max spectral radius {l.worst:.4f} at J = {l.worst_inertia:.4g} kg m^2  "
                       f"{verdict}")
        _say(args, f"Time grid: cycle {grid['cycle_time_s']:.9g} s = {grid['steps_per_cycle']:.9g} steps of "
                   f"{grid['step_s']:g} s ({guards.format_bytes(grid['bytes_per_cycle'])} per simulated cycle)")
        if not stable:
            bad = next(l for l in loops if not l.stable)
            _say(args, f"rig '{rig.name}' REJECTED: the {bad.loop} loop is unstable ({bad.describe()})")
        elif not grid["whole"]:
            _say(args, f"rig '{rig.name}' REJECTED: {grid['message']}")
        elif not fits:
            _say(args, f"rig '{rig.name}' REJECTED: one cycle needs {guards.format_bytes(grid['bytes_per_cycle'])}, "
                       f"more than the {guards.format_bytes(guards.MAX_RUN_BYTES)} a run may use")
        if out is not None:
            from . import plots
            from .drivetrain.stability import step_response

            b = sim._build
            j_lo, j_hi = loops[0].inertias[0], loops[0].inertias[-1]
            spec = {"current": (0.02, 1.0), "velocity": (0.03, 1.0), "position": (0.2, 0.01)}
            responses = {
                loop: [(j, *step_response(b.motor, b.drive, loop, j, sim.substeps, dur, amp), amp) for j in (j_lo, j_hi)]
                for loop, (dur, amp) in spec.items()
            }
            plots.step_response_figure(responses, out / "step_responses.png", rig_name=rig.name)
            _say(args, f"wrote {out / 'step_responses.png'}")
    if not ok and (args.quiet or args.json):
        log.warning(f"rig '{rig.name}' REJECTED by the check" + ("" if args.json else " (run without --quiet for why)"))
    return EXIT_OK if ok else EXIT_NOT_ACCEPTABLE


def _cmd_mesh(args):
    from . import cad

    report = cad.mesh_report(args.path, units=args.units, mass=args.mass, density=args.density, about=args.about)
    _result(args, report)
    _say(args, cad.format_mesh_report(report))
    return EXIT_OK


def _unit_of(key, flat):
    """The unit of a ``prototype rig`` key, from the rig schema's field metadata (``'-'``: dimensionless).

    Joint friction keys take the unit of their joint's type (revolute: ``N m``, ``N m s``, ``rad/s``;
    prismatic: ``N``, ``N s/m``, ``m/s``); a pose is ``[m, m, deg]``; text and switches have none (``''``).
    """
    from .rig import field_meta

    value = flat.get(key)
    if isinstance(value, (str, bool)):
        return ""
    parts = key.split(".")
    if parts[0] == "properties":  # resolved mass properties: properties.BODY.mass|com|inertia_at_com
        return {"mass": "kg", "com": "m", "inertia_at_com": "kg m^2"}.get(parts[-1], "")
    if parts[0] == "bodies" and len(parts) == 4 and parts[2] == "points":  # bodies.NAME.points.POINT
        return "m"
    if parts[-1] == "pose":
        return "m, m, deg"
    f = field_meta(key)
    if f is None or (value is None and not f.metadata.get("unit")):
        return "" if value is None else "-"
    unit = f.metadata.get("unit") or "-"
    if " or " in unit and parts[0] == "joints":  # 'N m or N': the joint's type decides
        revolute, prismatic = unit.split(" or ")
        unit = revolute if flat.get(f"joints.{parts[1]}.type") == "revolute" else prismatic
    return unit


def _cmd_rig(args):
    from .rig import bundled_rigs, consistency_report, format_consistency_report, load_rig

    if args.from_cad is not None:
        return _rig_from_cad(args)
    if args.rig is None:
        rigs = [(name, load_rig(name).description) for name in bundled_rigs()]
        _result(args, {"rigs": [{"name": n, "description": d} for n, d in rigs]})
        for name, description in rigs:
            _say(args, f"{name:16s} {description}")
        return EXIT_OK
    rig = load_rig(args.rig)
    flat = rig.to_flat_dict()
    units = {k: _unit_of(k, flat) for k in flat}
    rows = consistency_report(rig)
    _result(args, {"rig": rig.name, "description": rig.description, "file": str(rig.path) if rig.path else None,
                   "parameters": {k: {"value": v, "unit": units[k] or None} for k, v in flat.items()},
                   "notes": list(rig.notes), "consistency": rows})
    for k, v in flat.items():
        unit = units[k]
        shown = "-" if v is None else v
        _say(args, f"{k:44s} {shown}" + (f"  [{unit}]" if unit else ""))
    for n in rig.notes:
        _say(args, f"note: {n}")
    _say(args)
    _say(args, format_consistency_report(rig, rows))
    return EXIT_OK


def _rig_from_cad(args):
    from .rig import template_from_assembly

    if args.out is None:
        raise PrototypeError("--from-cad needs --out RIG.toml (the rig file to write)")
    out = Path(args.out)
    if out.exists():
        raise PrototypeError(f"--out {str(out)!r}: exists; choose a new file (nothing is overwritten)")
    if not (args.density > 0 and args.density < 1e5):
        raise PrototypeError(f"--density {args.density!r}: must be a density in kg/m^3 (> 0)")
    text = template_from_assembly(args.from_cad, out, density=args.density)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}: one body per part; fill in the joints and the driven joint, then: prototype rig {out}")
    return 0


def load_study(name):
    """The module of a study (``prototype.studies.NAME``: shipped with the package, runs from any folder)."""
    from .studies import load

    return load(name)


from .studies import ON_DEMAND, STUDIES  # noqa: E402  (the studies, in the order `prototype study all` runs them)


def _cmd_study(args):
    names = STUDIES if args.name == "all" else (args.name,)
    with output_folder(args.out) as out:
        return _run_studies(args, names, out)


def _run_studies(args, names, out):
    """Run the studies; exit status 1 when a table holds an optimum that did not converge or is infeasible."""
    import inspect
    import time

    from .progress import LINE, step
    from .studies import _common

    done = []
    flagged = []
    t_all = time.perf_counter()
    for k, name in enumerate(names):
        mod = load_study(name)
        kwargs = {}
        params = inspect.signature(mod.main).parameters
        if "workers" in params:
            kwargs["workers"] = args.workers
        if "scheduler" in params:
            kwargs["scheduler"] = args.scheduler
        t0 = time.perf_counter()
        log.info(f"study {name} ...", extra=LINE)
        target = out / name if args.name == "all" else out
        _common.begin()
        mod.main(target, quick=args.quick, **kwargs)
        bad = [(label, status) for label, status in _common.used() if status != _common.CONVERGED]
        flagged += [(name, label, status) for label, status in bad]
        done.append((name, target, time.perf_counter() - t0, len(bad)))
        log.info(f"study {name}: done in {done[-1][2]:.1f} s -> {target}"
                 + (f" ({len(bad)} optimum/optima not converged)" if bad else ""),
                 extra=step("studies", k + 1, len(names)) if len(names) > 1 else LINE)
    index = None
    if args.name == "all":
        lines = ["# Studies", "", f"Wall time of all studies: {time.perf_counter() - t_all:.1f} s"
                 f"{' (quick mode)' if args.quick else ''}.", ""]
        if flagged:
            lines += [f"**{len(flagged)} optimum/optima did not converge or are infeasible** (column `optimum` of "
                      "the tables).", ""]
        for name, target, wall, _ in done:
            lines.append(f"## {name} ({wall:.1f} s)")
            lines.append("")
            for f in sorted(target.iterdir()):
                if f.suffix in (".md", ".csv", ".png"):
                    rel = f.relative_to(out)
                    lines.append(f"- [{rel}]({rel})" if f.suffix != ".png" else f"- ![{rel}]({rel})")
            lines.append("")
        index = out / "index.md"
        index.write_text("\n".join(lines))
    _result(args, {"studies": [{"name": n, "out": str(t), "wall_time_s": w, "unconverged_optima": u}
                               for n, t, w, u in done],
                   "unconverged_optima": [{"study": n, "optimum": l, "status": st} for n, l, st in flagged],
                   "index": str(index) if index else None, "acceptable": not flagged})
    for name, target, wall, _ in done:
        _say(args, f"wrote {target} ({name}, {wall:.1f} s)")
    if index is not None:
        _say(args, f"wrote {index}")
    if flagged:
        shown = "; ".join(f"{n}: {l} {st}" for n, l, st in flagged[:6]) + (" ..." if len(flagged) > 6 else "")
        log.warning(f"{len(flagged)} optimum/optima of the study tables did not converge or are infeasible "
                    f"(column 'optimum'): {shown}" + (" (--quick runs few iterations)" if args.quick else ""))
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def _cmd_jred(args):
    with output_folder(args.out):
        summary = load_study("jred").main(args.out, rig=args.rig)
    _result(args, dict(summary, csv=str(Path(args.out) / "jred.csv"), figure=str(Path(args.out) / "jred.png")))
    _say(args, f"wrote {Path(args.out) / 'jred.csv'} and {Path(args.out) / 'jred.png'}")
    return EXIT_OK


def _json_ready(value):
    """Plain JSON: numpy scalars and arrays as Python values, NaN and infinities as null."""
    from .jsonio import json_ready

    return json_ready(value)


def _slider_travel_map(rig_name, cam):
    """The rig's output coordinate (``[output]``, e.g. the slider travel) over the cam's input range, in metres.

    Glue to the mechanism model: the exact position analysis of the linkage on a
    fine input-angle grid, handed to :meth:`SlaveMap.from_samples`.
    """
    import math

    import numpy as np

    from .kernel import pack
    from .mechanism.kinematics import output_series
    from .motion.camtable import SlaveMap
    from .rig import load_rig
    from .simulation import cam_range

    rig = load_rig(rig_name)
    if rig.linkage.output is None or rig.linkage.output.direction is None:
        raise PrototypeError(f"rig '{rig.name}': --slave-unit mm needs an [output] with a direction (a travel) in the "
                             "rig file")
    lo, hi = cam_range(cam)
    build = pack(rig, (lo, hi), 62.5e-6)
    step = 1e-3  # [rad]; a grid through the output's reference angle, so that the travel is exactly 0 there
    ref = rig.linkage.output.theta_ref
    k = np.arange(math.floor((lo - 0.05 - ref) / step), math.ceil((hi + 0.05 - ref) / step) + 1)
    theta = ref + k * step
    travel = output_series(rig.linkage, build.configurations, theta)[0]
    return SlaveMap.from_samples(theta, travel, f"{rig.linkage.output.label} (rig {rig.name})")


def _cmd_cam(args):
    from .motion.cam import Cam
    from .motion.camtable import TableUnits, default_extension, export_cam_table

    if args.slave_unit == "mm" and args.rig is None:
        raise PrototypeError("--slave-unit mm needs the rig: --rig NAME (the slider travel comes from its kinematics)")
    if args.rig is not None and args.slave_unit != "mm":
        raise PrototypeError(f"--rig {args.rig} is only used with --slave-unit mm (slider travel)")
    if args.max_error_mm is not None and args.slave_unit != "mm":
        raise PrototypeError(f"--max-error-mm {args.max_error_mm:g} needs --slave-unit mm; "
                             f"with --slave-unit {args.slave_unit} use --max-error-deg")
    if args.max_error_deg is not None and args.slave_unit == "mm":
        raise PrototypeError(f"--max-error-deg {args.max_error_deg:g} with --slave-unit mm: use --max-error-mm")
    if args.counts_per_rev is None and "counts" in (args.master_unit, args.slave_unit):
        raise PrototypeError("the counts unit needs --counts-per-rev N (encoder counts per revolution)")
    if args.counts_per_rev is not None and not args.counts_per_rev > 0:
        raise PrototypeError(f"--counts-per-rev {args.counts_per_rev:g}: must be > 0 counts per revolution")
    if args.counts_per_rev is not None and "counts" not in (args.master_unit, args.slave_unit):
        raise PrototypeError(f"--counts-per-rev {args.counts_per_rev:g} is only used with a counts unit")
    cam = Cam.load(args.law)
    units = TableUnits(master=args.master_unit, slave=args.slave_unit, counts_per_rev=args.counts_per_rev,
                       slave_map=_slider_travel_map(args.rig, cam) if args.slave_unit == "mm" else None)
    tolerance = args.max_error_mm
    if args.max_error_deg is not None:
        tolerance = args.max_error_deg * (1.0 if args.slave_unit == "deg" else units.counts_per_rev / 360.0)
    out = Path(args.out) if args.out else Path(args.law).parent / f"cam_{args.format}{default_extension(args.format)}"
    report = export_cam_table(cam, out, args.format, n_points=args.points, tolerance=tolerance,
                              max_points=args.max_points, equidistant=args.equidistant, units=units,
                              separator=args.sew_separator, tag_name=args.tag_name,
                              tolerance_name="--max-error-mm" if args.slave_unit == "mm" else "--max-error-deg")
    _result(args, report)
    _say(args, f"wrote {out}: {report['format']} table, {report['points']} points, "
               f"master {args.master_unit} 0..{report['master_range'][1]:g}, slave {args.slave_unit}, "
               f"{report['interpolation'].replace('_', ' ')} interpolation error "
               f"{report['max_interpolation_error']:.3g} {report['error_unit']}")
    return EXIT_OK


def _cmd_optimize(args):
    from .costs import InfeasibleLimitsError
    from .motion.camtable import export_point_table, export_xyva_table
    from .optimize import optimize, summary_dict

    limits = {
        "tracking_error_deg": args.max_tracking_error_deg,
        "torque": args.max_torque,
        "speed": args.max_speed,
        "acceleration": args.max_acceleration,
        "jerk": args.max_jerk,
        "winding_temperature_c": args.max_winding_temperature_c,
        "ambient_c": args.ambient_c,
    }
    rig = _load_rig(args)
    with output_folder(args.out) as out:
        try:
            res = optimize(
                rig, cost=args.cost, spline=args.spline, breakpoints=args.breakpoints, fidelity=args.fidelity,
                starts=args.starts, limits={k: v for k, v in limits.items() if v is not None}, verify=True,
                progress=not args.quiet, seed=args.seed, cycle=args.cycle, max_iterations=args.max_iterations,
                polish_iterations=args.polish_iterations, gradients=args.gradients,
            )
        except InfeasibleLimitsError as exc:
            if exc.result is None:  # refused before any evaluation (limits no law can meet): bad input
                raise
            res = exc.result  # the solve ran: report its least-violation point (exit 1 below)
            res.message = str(exc)
    summary = summary_dict(res)
    summary["reported_point"] = "least violation" if not any(r["feasible"] for r in res.starts) else "best feasible"
    thermal = _winding_report(res)
    if thermal is not None:
        summary["winding_temperature"] = thermal
    write_json(out / "summary.json", summary)
    write_json(out / "history.json", res.history, indent=None)
    res.cam.save(out / "law.json")
    export_point_table(res.cam, out / "cam_points.csv")
    export_xyva_table(res.cam, out / "cam_xyva.csv")
    if not args.no_figures and res.optimal_result is not None:
        from . import plots

        plots.optimize_figures(res.initial_cam, res.cam, res.initial_result, res.optimal_result, out)
    c0 = res.initial["per_cycle"][res.cycle] if res.initial else None
    c1 = res.optimal["per_cycle"][res.cycle] if res.optimal else None
    _result(args, summary)
    _say(args, f"cost {res.cost} ({res.spline}, n = {res.breakpoints}, {res.fidelity}, start {res.start + 1} of "
               f"{len(res.starts)} {'won' if res.feasible else 'least violation'}): "
               f"{'success' if res.success else 'FAILED'}: {res.message}")
    if c0 is not None and c1 is not None:
        rel = summary["relative_change"]
        _say(args, f"  on {res.verified_on}: grid energy {c0['grid_energy_J']:.3f} -> {c1['grid_energy_J']:.3f} J "
                   f"({100 * rel['grid_energy_J']:+.1f} %), peak grid power {c0['peak_grid_power_W']:.1f} -> "
                   f"{c1['peak_grid_power_W']:.1f} W ({100 * rel['peak_grid_power_W']:+.1f} %)")
    if thermal is not None:
        _say(args, f"  steady winding temperature of cycle {res.cycle} on {res.verified_on}: "
                   f"{thermal['initial_C']:.1f} -> {thermal['optimal_C']:.1f} degC (limit {thermal['limit_C']:g} degC "
                   f"at {thermal['ambient_C']:g} degC ambient)")
    _say(args, f"  {res.nit} iterations, {res.nfev} evaluations, {res.wall_time_s:.1f} s; active constraints: "
         + (", ".join(sorted({a['constraint'] for a in res.active_constraints})) or "none"))
    _say(args, f"wrote {out / 'summary.json'}, law.json"
         + (" (the least-violation point)" if not res.feasible else "")
         + ", cam_points.csv, cam_xyva.csv, history.json" + ("" if args.no_figures else " and figures"))
    if not res.success:
        log.warning(f"the optimisation did not succeed: {res.message}"
                    + ("" if res.feasible else " (law.json is the least-violation point)"))
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def _winding_report(res):
    """Steady winding temperature of the Poly5 and the optimal law (cost cycle) when it was limited."""
    lim = res.limits
    if lim.winding_temperature is None or res.optimal_result is None or res.initial_result is None:
        return None
    from .sizing import cycle_mean_losses

    model = lim.thermal
    temps = {k: model.temperature(*cycle_mean_losses(r, res.cycle))
             for k, r in (("initial_C", res.initial_result), ("optimal_C", res.optimal_result))}
    return {"limit_C": lim.winding_temperature, "ambient_C": model.ambient_c, "cycle": res.cycle, **temps,
            "margin_K": lim.winding_temperature - temps["optimal_C"], "network": model.how}


def _cmd_pareto(args):
    from .optimize.pareto import pareto_front

    limits = {"tracking_error_deg": args.max_tracking_error_deg, "torque": args.max_torque}
    rig = _load_rig(args)
    with output_folder(args.out) as out:
        res = pareto_front(rig, points=args.points, spline=args.spline, breakpoints=args.breakpoints,
                           limits={k: v for k, v in limits.items() if v is not None}, workers=args.workers,
                           peak_starts=args.starts, seed=args.seed, max_iterations=args.max_iterations,
                           progress=not args.quiet)
        res.write(out, figures=not args.no_figures)
    _result(args, res.to_dict())
    _say(args, res.table())
    front = res.front
    _say(args, f"front of rig '{res.rig}': {len(front)} of {len(res.points)} points feasible and non-dominated, "
               f"{front[0]['peak_grid_power_W']:.1f} W / {front[0]['grid_energy_J']:.3f} J to "
               f"{front[-1]['peak_grid_power_W']:.1f} W / {front[-1]['grid_energy_J']:.3f} J; {res.wall_time_s:.1f} s"
               if front else f"no feasible point on the front of rig '{res.rig}' ({res.wall_time_s:.1f} s)")
    _say(args, f"wrote {out / 'pareto.csv'}, pareto.json, point_*/law.json" + ("" if args.no_figures else ", pareto.png"))
    if not front:
        log.warning(f"no feasible, non-dominated point on the front of rig '{res.rig}'")
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def _cmd_batch(args):
    from .batch import BatchError, load_batch, run_batch
    from .store import CaseStore

    if args.workers is not None and args.workers < 0:
        raise BatchError(f"--workers {args.workers}: must be >= 0")
    if args.export:
        check_output_file(args.export, "--export")
    batch = load_batch(args.batch_file)
    try:
        report = run_batch(batch, args.store, workers=args.workers, scheduler=args.scheduler,
                           dask_local=args.dask_local, progress=not args.quiet, retry_failed=args.retry_failed,
                           timeseries=True if args.timeseries else None)
    except KeyboardInterrupt:
        print("prototype: interrupted; finished cases are in the store: run the same command again to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    path = None
    if args.export:
        with CaseStore(args.store, create=False, readonly=True) as st:
            path = st.export(args.export, batch.name)
    _result(args, {"batch": report.name, "store": report.store, "backend": report.backend, "total": report.total,
                   "skipped": report.skipped, "ran": report.ran, "done": report.done, "failed": report.failed,
                   "failed_total": report.failed_total, "duplicates": report.duplicates,
                   "limit_breaches_total": report.limit_breaches_total, "unconverged_total": report.unconverged_total,
                   "wall_time_s": report.wall_time_s, "acceptable": report.acceptable,
                   "failures": [{"case_id": c, "label": l, "error": e} for c, l, e in report.failures],
                   "export": str(path) if path else None})
    _say(args, report.describe())
    if report.limit_breaches_total:
        _say(args, f"  {report.limit_breaches_total} done case(s) breach a limit of their rig (limits_ok false in the "
                   "store and the export)")
    for cid, label, error in report.failures[:20]:
        _say(args, f"  failed {cid[:12]} {label}: {error}")
    if len(report.failures) > 20:
        _say(args, f"  ... and {len(report.failures) - 20} more (see the store or the export)")
    if path is not None:
        _say(args, f"wrote {path}")
    if not report.acceptable:
        why = [f"{n} {what}" for n, what in ((report.failed_total, "failed"),
                                             (report.limit_breaches_total, "breach a limit"),
                                             (report.unconverged_total, "did not converge or are infeasible"))
               if n]
        log.warning(f"batch '{report.name}': not every case is acceptable: {', '.join(why)}")
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def _unique_labels(traces):
    labels, seen = [], {}
    for t in traces:
        base = t.label
        seen[base] = seen.get(base, 0) + 1
        labels.append(base if seen[base] == 1 else f"{base}_{seen[base]}")
    return labels


def _cmd_validate(args):
    from .rig import load_rig
    from .traces import compare, load_traces

    rig = load_rig(args.rig)
    traces = [load_traces(m) for m in args.traces]
    with output_folder(args.out) as out:
        comparisons = []
        for t in traces:
            log.info(f"simulating {t.label} ({t.source}) on rig '{rig.name}' ({args.fidelity}) ...")
            comparisons.append(compare(rig, t, fidelity=args.fidelity))
    labels = _unique_labels(traces)
    for c, label in zip(comparisons, labels):
        c.write_csv(out / f"aligned_{label}.csv")
        if not args.no_figures:
            from . import plots

            plots.trace_overlay_figure(
                c.figure_panels(), out / f"overlay_{label}.png",
                title=f"{label} ({c.trace.source}) against rig '{rig.name}', {args.fidelity}")
    doc = {"rig": rig.name, "rig_file": str(rig.path) if rig.path else None, "fidelity": args.fidelity,
           "runs": [dict(c.to_dict(), label=label) for c, label in zip(comparisons, labels)]}
    write_json(out / "validation.json", doc)
    _result(args, doc)
    for c in comparisons:
        _say(args, c.format())
    _say(args, f"wrote {out / 'validation.json'}, aligned_*.csv" + ("" if args.no_figures else " and overlay_*.png"))
    return EXIT_OK


def _cmd_identify(args):
    from . import identify as idf
    from .rig import load_rig
    from .traces import load_traces

    rig = load_rig(args.rig)
    keys = idf.parse_parameter_list(args.params)
    initial = idf.parse_assignments(args.initial, "--initial")
    bounds = idf.parse_assignments(args.bounds, "--bounds", ranged=True)
    traces = [load_traces(m) for m in args.traces]
    from .progress import LINE

    say = None if args.quiet else (lambda text: log.info(text, extra=LINE))
    sens = {"standard": True, "all": "all", "off": False}[args.sensitivity]
    request = idf.IdentifyRequest(rig, traces, keys, fidelity=args.fidelity, initial=initial, bounds=bounds,
                                  fit_shift=not args.no_fit_shift, reweight=not args.no_reweight,
                                  max_nfev=args.max_evaluations, bootstrap=args.bootstrap, sensitivity=sens)
    with output_folder(args.out):
        ident = idf.run_identification(request, progress=say)
    written = idf.save(ident, args.out, figures=not args.no_figures)
    if args.json:
        _print_json(json.loads(Path(written["json"]).read_text()))
    _say(args, ident.format_report())
    _say(args, f"wrote {written['rig']}, {written['json']}, {written['report']}, {written['markdown']}"
         + ("" if args.no_figures else " and overlay_*.png, residuals_*.png"))
    _say(args, f"use it: prototype simulate --rig {written['rig']} --out DIR")
    if not ident.success:
        log.warning("the identification did not converge (see the report)")
        return EXIT_NOT_ACCEPTABLE
    return EXIT_OK


def _cmd_size(args):
    from .sizing_cli import _cmd_size as run

    return run(args)


def _cmd_machine(args):
    from .machine_cli import _cmd_machine as run

    return run(args)


def _cmd_design(args):
    from .design_cli import cmd_design

    return cmd_design(args)


_COMMANDS = {
    "size": _cmd_size,
    "machine": _cmd_machine,
    "design": _cmd_design,
    "study": _cmd_study,
    "simulate": _cmd_simulate,
    "check": _cmd_check,
    "mesh": _cmd_mesh,
    "cad": _cmd_cad,
    "rig": _cmd_rig,
    "jred": _cmd_jred,
    "optimize": _cmd_optimize,
    "pareto": _cmd_pareto,
    "cam": _cmd_cam,
    "batch": _cmd_batch,
    "validate": _cmd_validate,
    "identify": _cmd_identify,
}


def main(argv=None):
    """Run ``prototype ARGS``; returns the exit status (:data:`EXIT_STATUS`)."""
    from . import progress

    parser = build_parser()
    args = parser.parse_args(argv)
    handler = progress.install(quiet=getattr(args, "quiet", False))
    try:
        status = _COMMANDS[args.command](args)
        handler.close_bar()
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not at interpreter exit
        return status
    except PrototypeError as exc:
        handler.close_bar()
        print(f"prototype: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        handler.close_bar()
        print("prototype: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # `prototype ... | head`: the reader has what it wanted; point stdout at /dev/null so that the
        # interpreter's final flush does not fail again, and leave quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # stdout without a file descriptor (in-process capture)
            pass
        return EXIT_BROKEN_PIPE
    finally:  # called in-process (tests, a notebook): the library's default logging again
        progress.uninstall()
        progress.install_default()


if __name__ == "__main__":
    sys.exit(main())
