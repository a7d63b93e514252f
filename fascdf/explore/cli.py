"""`fascdf explore [SCENARIO]`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fascdf.errors import UserError

DEFAULT_PORT = 8765          # fascdf explore
#: the explorer's default: the compiled blocks when they are built (a 30 s run in a fraction of a second)
DEFAULT_SCENARIOS = ("paper_sim_d2_c", "paper_sim_d2")


def default_scenario() -> str:
    """paper_sim_d2_c when its FMUs (the compiled blocks) are built, else paper_sim_d2."""
    from fascdf.sim.scenario import load_scenario, resolve_scenario

    for name in DEFAULT_SCENARIOS[:-1]:
        try:
            scenario = load_scenario(resolve_scenario(name))
        except UserError:
            continue
        if all(component.fmu.is_file() for component in scenario.components.values()):
            return name
    return DEFAULT_SCENARIOS[-1]


def command_explore(args: argparse.Namespace) -> int:
    from fascdf.cli.run import read_request
    from fascdf.explore.session import Explorer, ExplorerApp
    from fascdf.explore.web import serve

    args.scenario = args.scenario or default_scenario()
    explorer = Explorer(read_request(args), Path(args.out))
    server = serve(ExplorerApp(explorer), args.host, args.port, "--port")
    print(f"fascdf explore {explorer.base.scenario.name}: open {server.url} (Ctrl-C stops)", flush=True)
    if args.open:
        import webbrowser

        webbrowser.open(server.url)
    try:
        server.serve_forever(poll_interval=0.5)
    except KeyboardInterrupt:
        print("fascdf explore: stopped", file=sys.stderr)
    finally:
        server.server_close()
        explorer.stop()
    return 0


def add_explore_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("explore", help="tune a scenario in the browser: every parameter change re-runs it")
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario file or name (default: paper_sim_d2_c when the compiled FMUs are built, "
                        "else paper_sim_d2)")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="preset a parameter (repeatable), e.g. observer.alpha=3")
    p.add_argument("--stop-time", type=float, default=None, metavar="SECONDS", help="stop time [s]")
    p.add_argument("--step", type=float, default=None, metavar="SECONDS", help="communication step [s]")
    p.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu", help="replace a component's FMU")
    p.add_argument("--compiled", action="store_true", help="swap in every compiled twin <Name>C.fmu")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: any free one)")
    p.add_argument("--host", default=None,
                   help="serve on this address instead of 127.0.0.1; the URL then carries a token (printed)")
    p.add_argument("--open", action="store_true", help="open the page in the browser")
    p.add_argument("--out", default="results/explore", metavar="DIR",
                   help="where \"save\" writes NAME.toml and the results folder NAME/ (default results/explore)")
    p.set_defaults(func=command_explore)
