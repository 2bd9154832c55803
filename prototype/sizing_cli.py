"""The former home of ``prototype size``, now :mod:`prototype.cli.size`; kept so that old imports and
``python -m prototype.sizing_cli`` still work."""
import sys

from .cli.size import SizeError, add_size_parser, main

__all__ = ["SizeError", "add_size_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
