"""`fascdf scenarios`: the scenarios a name finds, where they are and what they are."""
from __future__ import annotations

import argparse


def command_scenarios(args: argparse.Namespace) -> int:
    from fascdf.sim.locations import SCENARIO_PATH_VARIABLE, list_scenarios, scenario_folders

    entries = list_scenarios()
    folders = scenario_folders()
    if not entries:
        where = ", ".join(str(f) for f in folders) or "no folder"
        print(f"no scenarios found (searched {where}); set {SCENARIO_PATH_VARIABLE} to folders of .toml files")
        return 0
    width = max(len(e.name) for e in entries)
    for folder in folders:
        here = [e for e in entries if e.path.parent == folder]
        if not here:
            continue
        print(f"{folder}:")
        for entry in here:
            hidden = f" (hidden by {entry.shadowed_by})" if entry.shadowed_by else ""
            print(f"  {entry.name:<{width}}  {entry.description}{hidden}")
    print(f"run one by name from any folder: fascdf run NAME; search path: {SCENARIO_PATH_VARIABLE}, "
          "then the project's scenarios/")
    return 0


def add_scenarios_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenarios", help="list the scenarios that names find, with their descriptions")
    p.set_defaults(func=command_scenarios)
