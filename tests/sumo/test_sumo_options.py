"""A user's extra SUMO options: split with one-line errors; the runner's own refused, naming what to use."""

from __future__ import annotations

import pytest

from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.job import Job, sumo_command, taxi_args
from pgmarl_sumo.sumo.sumo_options import owned_problem, runner_options, split_sumo_args, writes_file


@pytest.mark.parametrize(("args", "problem"), [
    ("--seed 1", "--seed: the runner sets it; use --seed"),
    ("--random", "--random: the runner sets it; use --seed"),
    ("--begin 10", "--begin: the runner sets it; use --begin"),
    ("-b 10", "-b (--begin): the runner sets it; use --begin"),
    ("--end 50", "--end: the runner sets it; use --horizon"),
    ("--end=50", "--end: the runner sets it; use --horizon"),
    ("--scale 3", "--scale: the runner sets it; use --demand"),
    ("-c x.sumocfg", "-c (--configuration-file): the runner sets it; use the SCENARIO argument"),
    ("--tripinfo-output notes.txt", "--tripinfo-output: the runner writes SUMO's outputs itself"),
    ("--fcd-output f.xml", "--fcd-output: the runner writes SUMO's outputs itself"),
    ("--output-prefix run-", "--output-prefix: the runner writes SUMO's outputs itself"),
    ("--save-configuration c.sumocfg", "--save-configuration: the runner writes SUMO's outputs itself"),
    ("--summary-output s.xml", "--summary-output: the runner writes SUMO's outputs itself"),
    ("--log sumo.log", "--log: the runner writes SUMO's outputs itself"),
    ("--device.rerouting.output w.xml", "--device.rerouting.output: the runner writes SUMO's outputs itself"),
    ("--collision.action none", "--collision.action: the runner sets it for every job"),
    ("--time-to-teleport -1 --device.taxi.dispatch-period 9", "--device.taxi.dispatch-period: the runner"),
])
def test_options_the_runner_owns_are_refused_by_name(args, problem):
    assert owned_problem(split_sumo_args(args)).startswith(problem)
    with pytest.raises(InputError, match="RunConfig.sumo_args: "):
        RunConfig(sumo_args=split_sumo_args(args))


@pytest.mark.parametrize("args", ["--time-to-teleport -1", "--device.rerouting.probability 1 "
                                  "--device.rerouting.explicit -E4F4", "--no-internal-links",
                                  "--lateral-resolution 0.8", "--weight-files w.xml"])
def test_other_options_pass_through(args):
    assert owned_problem(split_sumo_args(args)) is None


def test_every_option_of_a_jobs_command_line_is_the_runners():
    job = Job(strategy="sumo-taxi", episode=0, seed=1, sumocfg="s.sumocfg", tasks=(), depots=(("E", 1.0),),
              closures=(), static_closures=(), demand=3.0, additional_files=("a.xml",))
    named = {a for a in (*sumo_command(job), *taxi_args(job, ("v0",))) if a.startswith("--")}
    assert named <= runner_options() and all(owned_problem([a, "x"]) for a in named)


def test_an_unbalanced_quote_is_one_line():
    with pytest.raises(ValueError, match="no closing quotation"):
        split_sumo_args('--seed "1')


def test_files_sumo_writes_are_told_from_files_it_reads():
    assert all(writes_file(n) for n in ("--tripinfo-output", "--log", "--device.ssm.file", "--netstate-dump"))
    assert not any(writes_file(n) for n in ("--net-file", "--gui-settings-file", "--weight-files",
                                             "--fcd-output.filter-edges.input-file", "--fcd-output.geo"))
