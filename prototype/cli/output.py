"""What a command writes: text and JSON on stdout, JSON files, output folders checked before the work."""
from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

from ..errors import PrototypeError
from ..jsonio import dumps, json_ready


def _say(args, text=""):
    """A line of the text result (stdout), unless ``--quiet`` or ``--json``."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        print(text)


def _print_json(doc):
    print(dumps(doc))


def _result(args, doc):
    """The JSON result (stdout) with ``--json`` (also with ``--quiet``: asked for explicitly)."""
    if getattr(args, "json", False):
        _print_json(doc)


def write_json(path, doc, indent=2):
    """Write plain JSON (numpy values as Python numbers, NaN and infinities as null, never ``NaN``)."""
    Path(path).write_text(dumps(doc, indent=indent) + "\n")


def _json_ready(value):
    """Plain JSON: numpy scalars and arrays as Python values, NaN and infinities as null."""
    return json_ready(value)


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
