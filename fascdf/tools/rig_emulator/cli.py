"""`fascdf rig-emulator` and `python -m fascdf.tools.rig_emulator`: options to an emulator."""
from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from typing import Any

from fascdf.errors import UserError
from fascdf.tools.rig_emulator.emulator import RigEmulator
from fascdf.tools.rig_emulator.emulator import __doc__ as EMULATOR_DOC
from fascdf.tools.rig_emulator.options import EmulatorOptions
from rig_fmu import protocol as p


def add_emulator_arguments(parser: argparse.ArgumentParser) -> None:
    d = EmulatorOptions()
    parser.add_argument("--host", default=d.host, help=f"address to listen on (default {d.host})")
    parser.add_argument("--port", type=int, default=d.port, help=f"UDP port (default {d.port}; 0 = any free port, printed)")
    parser.add_argument("--mode", choices=p.MODES, default=d.mode, help="lockstep (default) or free")
    parser.add_argument("--tick", type=float, default=d.tick, help=f"internal tick = RK4 sub-step [s] (default {d.tick:g})")
    parser.add_argument("--publish-period", type=float, default=d.publish_period,
                        help=f"free: a STATE every this many s, rounded to ticks (default {d.publish_period:g})")
    parser.add_argument("--watchdog", type=float, default=d.watchdog,
                        help=f"zero the torque after this long without a command [s] (default {d.watchdog:g})")
    faults = parser.add_argument_group("fault injection (outgoing STATE datagrams; --drop-in: incoming STEP/COMMAND)")
    faults.add_argument("--drop", type=float, default=0.0, metavar="P", help="drop each datagram with probability P")
    faults.add_argument("--drop-in", type=float, default=0.0, metavar="P", help="drop each incoming datagram with probability P")
    faults.add_argument("--delay", type=float, default=0.0, metavar="S", help="delay datagrams by S seconds")
    faults.add_argument("--delay-probability", type=float, default=1.0, metavar="P", help="... each with probability P (default 1)")
    faults.add_argument("--duplicate", type=float, default=0.0, metavar="P", help="send each datagram twice with probability P")
    faults.add_argument("--reorder", type=float, default=0.0, metavar="P",
                        help="hold a datagram back and send it after the next one, with probability P")
    faults.add_argument("--reorder-hold", type=float, default=d.reorder_hold, metavar="S",
                        help=f"longest hold of a reordered datagram (default {d.reorder_hold:g} s)")
    faults.add_argument("--freeze-after", type=float, default=None, metavar="S",
                        help="stop answering (stay alive) S seconds after the first CONFIG")
    faults.add_argument("--freeze-after-datagrams", type=int, default=None, metavar="N",
                        help="stop answering after N datagrams received")
    faults.add_argument("--die-after", type=float, default=None, metavar="S", help="exit S seconds after the first CONFIG")
    faults.add_argument("--die-after-datagrams", type=int, default=None, metavar="N", help="exit after N datagrams received")
    faults.add_argument("--seed", type=int, default=0, help="random seed of the fault injection (default 0)")
    parser.add_argument("--once", action="store_true", help="exit after the first run's STOP")


def options_from_args(args: argparse.Namespace) -> EmulatorOptions:
    names = {f.name for f in fields(EmulatorOptions)}
    return EmulatorOptions(**{k: v for k, v in vars(args).items() if k in names})


def command_rig_emulator(args: argparse.Namespace) -> int:
    emulator = RigEmulator(options_from_args(args))
    emulator.bind()
    return emulator.serve()


def add_rig_commands(subparsers: Any) -> None:
    """Add `rig-emulator` to fascdf's subcommands (cli.parser() calls this)."""
    parser = subparsers.add_parser("rig-emulator", help="play a rig's real-time simulator for fmus/RigInterface.fmu",
                                   description=EMULATOR_DOC.split("\n\n")[0])
    add_emulator_arguments(parser)
    parser.set_defaults(func=command_rig_emulator)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fascdf.tools.rig_emulator", description=EMULATOR_DOC.split("\n\n")[0])
    add_emulator_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return command_rig_emulator(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


