"""The CLI's first hour: every command's help in option groups, built without loading the simulator
or the numeric stack, and the parser of one command the same as the full one's."""

from __future__ import annotations

import subprocess
import sys

import pytest

from pgmarl_sumo.cli.main import COMMANDS, build_parser

HEAVY = ("sumolib", "libsumo", "traci", "scipy", "pandas", "numba", "matplotlib")
#: the option groups of each command's help, in order
GROUPS = {
    "run": ["scenario", "fleet and tasks", "closures and information", "strategies", "output",
            "training (when no --policy is given)"],
    "edges": ["which edges"], "replay": ["episode", "output"], "sweep": ["output", "workers"],
    "train": ["where to learn", "fleet and tasks", "output", "training", "--in-sumo rollouts"],
    "paper": ["scenarios", "strategies", "output", "training"], "ablate": ["study", "output"],
}


def _subparser(name: str):
    return build_parser(name)._subparsers._group_actions[0].choices[name]


@pytest.mark.parametrize("name", sorted(GROUPS))
def test_every_command_shows_its_options_in_groups(name) -> None:
    titles = [g.title for g in _subparser(name)._action_groups][2:]  # after positionals and options
    assert titles == GROUPS[name]


def test_scenario_new_groups_its_options() -> None:
    new = _subparser("scenario")._subparsers._group_actions[0].choices["new"]
    assert [g.title for g in new._action_groups][2:] == ["network (one of)", "traffic"]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_loads_neither_the_simulator_nor_the_numeric_stack(name) -> None:
    code = (f"import sys\nfrom pgmarl_sumo.cli.main import main\ntry:\n    main([{name!r}, '--help'])\n"
            f"except SystemExit:\n    pass\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout[-300:]


def test_the_top_level_help_lists_every_command(capsys) -> None:
    from pgmarl_sumo.cli.main import main

    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(f"    {name} " in out for name in COMMANDS)


def test_one_commands_parser_reads_as_the_full_one() -> None:
    argv = ["run", "district10", "--fleet", "4", "--close", "E4F4@30:600", "--out", "x"]
    assert vars(build_parser("run").parse_args(argv)) == vars(build_parser().parse_args(argv))
