"""`fascdf rig-emulator` and `python -m fascdf.tools.rig_emulator`: options to an emulator."""
from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from pathlib import Path
from typing import Any

from fascdf.errors import UserError
from fascdf.tools.rig_emulator.certificates import (
    CLIENT_CERT,
    SERVER_CERT,
    SERVER_KEY,
    TRUSTED_FOLDER,
    make_certificates,
)
from fascdf.tools.rig_emulator.emulator import RigEmulator
from fascdf.tools.rig_emulator.emulator import __doc__ as EMULATOR_DOC
from fascdf.tools.rig_emulator.opcua_security import SECURITY_MODES, SecurityOptions
from fascdf.tools.rig_emulator.opcua_server import DEFAULT_OPCUA_PORT, OpcUaRigEmulator
from fascdf.tools.rig_emulator.options import DEFAULT_PORT, EmulatorOptions
from rig_fmu import protocol as p

TRANSPORTS = ("udp", "opcua")


def add_emulator_arguments(parser: argparse.ArgumentParser) -> None:
    d = EmulatorOptions()
    parser.add_argument("--transport", choices=TRANSPORTS, default="udp",
                        help="udp (the datagram protocol, default) or opcua (an OPC UA server, asyncua)")
    parser.add_argument("--host", default=d.host, help=f"address to listen on (default {d.host})")
    parser.add_argument("--port", type=int, default=None,
                        help=f"port (default {d.port} for udp, {DEFAULT_OPCUA_PORT} for opcua; 0 = any free port, "
                             f"printed)")
    parser.add_argument("--mode", choices=p.MODES, default=d.mode, help="lockstep (default) or free")
    parser.add_argument("--tick", type=float, default=d.tick,
                        help=f"internal tick = RK4 sub-step [s] (default {d.tick:g})")
    parser.add_argument("--publish-period", type=float, default=d.publish_period,
                        help=f"free: a STATE every this many s, rounded to ticks (default {d.publish_period:g})")
    parser.add_argument("--watchdog", type=float, default=d.watchdog,
                        help=f"zero the torque after this long without a command [s] (default {d.watchdog:g})")
    faults = parser.add_argument_group("fault injection (outgoing STATE datagrams; --drop-in: incoming STEP/COMMAND)")
    faults.add_argument("--drop", type=float, default=0.0, metavar="P", help="drop each datagram with probability P")
    faults.add_argument("--drop-in", type=float, default=0.0, metavar="P",
                        help="drop each incoming datagram with probability P")
    faults.add_argument("--delay", type=float, default=0.0, metavar="S", help="delay datagrams by S seconds")
    faults.add_argument("--delay-probability", type=float, default=1.0, metavar="P",
                        help="... each with probability P (default 1)")
    faults.add_argument("--duplicate", type=float, default=0.0, metavar="P",
                        help="send each datagram twice with probability P")
    faults.add_argument("--reorder", type=float, default=0.0, metavar="P",
                        help="hold a datagram back and send it after the next one, with probability P")
    faults.add_argument("--reorder-hold", type=float, default=d.reorder_hold, metavar="S",
                        help=f"longest hold of a reordered datagram (default {d.reorder_hold:g} s)")
    faults.add_argument("--freeze-after", type=float, default=None, metavar="S",
                        help="stop answering (stay alive) S seconds after the first CONFIG")
    faults.add_argument("--freeze-after-datagrams", type=int, default=None, metavar="N",
                        help="stop answering after N datagrams received")
    faults.add_argument("--die-after", type=float, default=None, metavar="S",
                        help="exit S seconds after the first CONFIG")
    faults.add_argument("--die-after-datagrams", type=int, default=None, metavar="N",
                        help="exit after N datagrams received")
    faults.add_argument("--seed", type=int, default=0, help="random seed of the fault injection (default 0)")
    faults.add_argument("--restart-after", type=float, default=None, metavar="S",
                        help="opcua: stop the server S seconds after the first Configure and start a fresh one")
    parser.add_argument("--once", action="store_true", help="exit after the first run's STOP")
    opcua = parser.add_argument_group("OPC UA security (--transport opcua)")
    opcua.add_argument("--security", choices=SECURITY_MODES, default="none",
                       help="none (default), sign or sign-encrypt (Basic256Sha256; needs --certs)")
    opcua.add_argument("--certs", type=Path, default=None, metavar="DIR",
                       help=f"server certificate and key ({SERVER_CERT}, {SERVER_KEY}) and the trusted client "
                            f"certificates ({CLIENT_CERT}, {TRUSTED_FOLDER}/*)")
    opcua.add_argument("--user", default=None, metavar="NAME", help="accept sessions of this user only")
    opcua.add_argument("--password-env", default=None, metavar="VAR",
                       help="the environment variable holding that user's password (never an argument)")
    parser.add_argument("--make-certs", type=Path, default=None, metavar="DIR",
                        help="write a self-signed server and client certificate pair into DIR, then exit")


def options_from_args(args: argparse.Namespace) -> EmulatorOptions:
    names = {f.name for f in fields(EmulatorOptions)}
    options = EmulatorOptions(**{k: v for k, v in vars(args).items() if k in names and v is not None})
    if getattr(args, "port", None) is None:
        options.port = DEFAULT_OPCUA_PORT if getattr(args, "transport", "udp") == "opcua" else DEFAULT_PORT
    return options


def command_rig_emulator(args: argparse.Namespace) -> int:
    if args.make_certs is not None:
        for path in make_certificates(args.make_certs):
            print(f"wrote {path}")
        return 0
    options = options_from_args(args)
    if args.transport == "opcua":
        security = SecurityOptions(args.security, args.certs, args.user, args.password_env)
        return OpcUaRigEmulator(options, security, args.restart_after).serve()
    for name in ("certs", "user", "password_env", "restart_after"):
        if getattr(args, name) is not None:
            raise UserError("rig-emulator", f"--{name.replace('_', '-')}", "applies to --transport opcua only",
                            "add --transport opcua, or leave it out")
    if args.security != "none":
        raise UserError("rig-emulator", "--security", "applies to --transport opcua only",
                        "the UDP protocol has no security: use --transport opcua")
    emulator = RigEmulator(options)
    emulator.bind()
    return emulator.serve()


def add_rig_commands(subparsers: Any) -> None:
    """Add `rig-emulator` to fascdf's subcommands (cli.parser() calls this)."""
    parser = subparsers.add_parser("rig-emulator", help="play a rig's real-time simulator for fmus/RigInterface.fmu",
                                   description=EMULATOR_DOC.split("\n\n")[0])
    add_emulator_arguments(parser)
    parser.set_defaults(func=command_rig_emulator)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fascdf.tools.rig_emulator",
                                     description=EMULATOR_DOC.split("\n\n")[0])
    add_emulator_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return command_rig_emulator(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


