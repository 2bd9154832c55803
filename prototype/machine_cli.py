"""The former home of ``prototype machine``: the command is now :mod:`prototype.cli.machine`, the machine's
runs on both bus settings :func:`prototype.machine_opt.run_both` and :func:`~prototype.machine_opt.machine_summary`;
kept so that old imports still work."""
from .cli.machine import add_machine_parser
from .machine_opt import machine_summary, run_both

__all__ = ["add_machine_parser", "machine_summary", "run_both"]
