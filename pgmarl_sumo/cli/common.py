"""What the commands share: one-line usage errors, the output and learning options, the backends."""

from __future__ import annotations

import argparse
import functools
import math
from collections.abc import Callable
from pathlib import Path

from pgmarl_sumo.core.errors import InputError

#: Options of the Q-learning and reward configs shared by ``paper``, ``run`` and ``train``.
LEARNING = [("q.state_kind", "--state"), "q.sensing", "q.alpha", "q.alpha_end", "q.gamma", "q.eps_start",
            "q.eps_end", "q.shared_table", "rewards.shaping", "rewards.eta",
            ("rewards.task", "--reward-task"), ("rewards.collision", "--reward-collision"),
            ("rewards.step", "--reward-step")]


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def synced(args: argparse.Namespace, *, steps: str | None = None) -> argparse.Namespace:
    """γ has one option: the rewards' ng shaping uses the Q-learning γ; ``steps`` names the step cap."""
    args.rewards__gamma = args.q__gamma
    if steps:
        args.q__max_steps = getattr(args, steps)
    return args


def add_output_options(p: argparse.ArgumentParser | argparse._ArgumentGroup, default: str | None,
                       what: str = "output folder", *, shown: str | None = None) -> None:
    """``--out`` (``shown`` says what a None default becomes), ``--overwrite`` and ``--quiet``."""
    p.add_argument("--out", default=default, help=f"{what} (default: {shown or default})")
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace an existing {what} this tool wrote (others are never replaced)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


Command = Callable[[argparse.Namespace], int | None]


def owning_out(kind: str = "dir", default: Callable[[argparse.Namespace], Path] | None = None,
               ) -> Callable[[Command], Command]:
    """A command that writes ``args.out`` runs as its owner (:func:`~pgmarl_sumo.runs.outputs.output_lock`,
    taken once the location passes :func:`~pgmarl_sumo.runs.outputs.check_output`): a second run into it
    is refused at once. ``default(args)`` gives the location when ``--out`` is not given. The command
    checks the location again, under the lock."""
    def wrap(command: Command) -> Command:
        @functools.wraps(command)
        def owned(args: argparse.Namespace) -> int | None:
            from pgmarl_sumo.runs.outputs import check_output, output_lock

            if args.out is None and default is not None:
                args.out = default(args)
            with output_lock(check_output(args.out, overwrite=args.overwrite, kind=kind)):
                return command(args)
        return owned
    return wrap


def add_job_timeout(p: argparse.ArgumentParser | argparse._ArgumentGroup, what: str = "an episode") -> None:
    """``--job-timeout SECONDS``."""
    p.add_argument("--job-timeout", type=float, metavar="SECONDS",
                   help=f"{what} whose simulation makes no progress (no simulated step) for this long is "
                   "killed and counted as a dead worker, retried like one (default: the larger of 600 s and "
                   "the horizon in simulated seconds)")


def job_timeout(args: argparse.Namespace) -> float | None:
    """The checked ``--job-timeout`` (None: the default)."""
    value = args.job_timeout
    if value is not None and not 0 < value < math.inf:
        raise InputError(f"--job-timeout: must be a number of seconds greater than 0, got {value:g}")
    return value


def scenario_path(arg: str | None) -> Path:
    """A ``.sumocfg`` path, or a bundled scenario name, or the default district."""
    from pgmarl_sumo.sumo_nets import DEFAULT_SCENARIO, resolve_scenario

    return resolve_scenario(arg or DEFAULT_SCENARIO)


def add_backend_options(p: argparse.ArgumentParser | argparse._ArgumentGroup, jobs: str) -> None:
    """``--workers N``, ``--backend local|ray`` and ``--address A`` of a command that runs ``jobs``."""
    p.add_argument("--workers", type=int, default=1,
                   help=f"{jobs} run in N parallel worker processes (default: 1, in this process)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray tasks (pip install \"pgmarl-sumo[ray]\")")
    p.add_argument("--address", help="a running Ray cluster's address (ray start --head prints it)")


def backend_options(args: argparse.Namespace, least: int = 1) -> dict:
    """The checked ``workers`` (at least ``least``), ``backend`` and ``address`` of
    :func:`add_backend_options`."""
    if args.workers < least:
        raise InputError(f"--workers: must be at least {least}, got {args.workers}")
    if args.address and args.backend != "ray":
        raise InputError("--address: only with --backend ray")
    if args.backend == "ray":
        from pgmarl_sumo.runs.ray_executor import require_ray

        require_ray()
    return {"workers": args.workers, "backend": args.backend, "address": args.address}
