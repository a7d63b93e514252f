"""Command line: fascdf build | run | check | plot | compare | explore | explain | scenarios | export-ssp | sweep
| sweep-plot | rig-emulator.

Exit codes: 0 done; 1 a run failed or diverged, or an expectation failed; 2 bad input (one
line naming the file, the field and the fix; nothing was run or written); 130 Ctrl-C;
143 SIGTERM.
"""
from __future__ import annotations

import argparse
import errno
import signal
import sys

import fascdf.cli.console as console
from fascdf import __version__
from fascdf.errors import UserError

EXIT_USAGE = 2
#: OS errors that mean the path given cannot be used (bad input: exit 2); others exit 1
PATH_ERRORS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR, errno.ENOENT, errno.EEXIST,
               errno.ENAMETOOLONG}


class Terminated(KeyboardInterrupt):
    """SIGTERM outside the stepping loop: handled exactly like Ctrl-C (the loop has its own flag)."""

    signal_number = getattr(signal, "SIGTERM", None)


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def parser() -> argparse.ArgumentParser:
    from fascdf.cli.check import add_check_command
    from fascdf.cli.compare import add_compare_command
    from fascdf.cli.plot import add_plot_command
    from fascdf.cli.run import add_run_commands
    from fascdf.cli.scenarios import add_scenarios_command
    from fascdf.explore.cli import add_explore_command
    from fascdf.tools.rig_emulator.cli import add_rig_commands
    from fascdf.tools.sweep.cli import add_sweep_commands  # cheap: dask loads when a sweep runs

    top = argparse.ArgumentParser(prog="fascdf", description=__doc__.split("\n\n")[0],
                                  epilog=__doc__.split("\n\n", 1)[1],
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    top.add_argument("--version", action="version", version=f"fascdf {__version__}")
    sub = top.add_subparsers(dest="command", required=True)
    add_run_commands(sub)
    add_check_command(sub)
    add_plot_command(sub)
    add_compare_command(sub)
    add_explore_command(sub)
    add_scenarios_command(sub)
    add_sweep_commands(sub)
    add_rig_commands(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    previous = None
    if hasattr(signal, "SIGTERM"):
        try:
            previous = signal.signal(signal.SIGTERM, _on_sigterm)
        except ValueError:  # not the main thread (an embedding program): leave its handlers alone
            previous = None
    try:
        return args.func(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as interrupt:
        how = "SIGTERM" if isinstance(interrupt, Terminated) else "Ctrl-C"
        print(f"interrupted ({how})", file=sys.stderr)
        return console.exit_code("interrupted", getattr(interrupt, "signal_number", None))
    except OSError as error:  # a path the OS refused, found only when used: one line, no traceback
        where = f"{error.filename}: " if error.filename else ""
        print(f"error: {where}{error.strerror or error}", file=sys.stderr)
        return EXIT_USAGE if error.errno in PATH_ERRORS else console.EXIT_FAILED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
