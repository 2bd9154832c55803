"""``python -m prototype.cli ARGS``: the same as ``prototype ARGS``."""
import sys

from prototype.cli import main

if __name__ == "__main__":
    sys.exit(main())
