"""Reading the project's TOML files (rigs, batches, trace mappings) with one-line errors."""
from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError
loads = tomllib.loads


def load_toml(path, error_cls, what="file"):
    """Parse a TOML file; problems raise ``error_cls`` with one line naming the file.

    Parameters
    ----------
    path : str or Path
    error_cls : type
        The :class:`prototype.errors.PrototypeError` subclass to raise.
    what : str
        What the file is, for the message (``"batch file"``, ``"mapping file"`` ...).
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error_cls(f"{what} {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise error_cls(f"{what} {str(path)!r}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise error_cls(f"{what} {str(path)!r}: cannot be read ({exc.strerror})") from None
