"""``vrp-oracle`` in the episode loop: served only from the release, waiting where the plan says."""

from __future__ import annotations

import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import TaskStatus
from pgmarl_sumo.sumo.tasks import Task

OPEN_4X4 = ["....", "....", "....", "...."]
DEPOTS = (("1,0>1,1", 10.0), ("2,0>2,1", 10.0))
#: one task at the start near vehicle 0, then two far east released later: a fleet that knows of them
#: drives there before their release
STREAM = (Task("now", "1,1>1,2", 50.0, 10.0), Task("east", "0,3>1,3", 50.0, 10.0, release_s=70.0),
          Task("south-east", "2,3>3,3", 50.0, 10.0, release_s=150.0))


def episode(strategy, tmp_path, tasks=STREAM, **options) -> ControlledEpisode:
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(tasks), depots=DEPOTS,
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path), objective="completion",
              **options)
    return ControlledEpisode(job, sim=FakeSim(net), network=net)


def drive(ep: ControlledEpisode, check=lambda ep, t: None) -> dict:
    steps = ep.steps()
    try:
        while True:
            check(ep, next(steps))
    except StopIteration as end:
        return end.value


@pytest.mark.parametrize("commit", ["late", "dispatch"])
def test_the_oracle_never_targets_nor_serves_a_request_before_its_release(commit, tmp_path):
    def no_future_target(ep, t):
        st = ep.state
        held = st.target[st.target >= 0]
        assert not (st.status[held] == TaskStatus.FUTURE).any(), t

    result = drive(episode("vrp-oracle", tmp_path, commit=commit), no_future_target)
    tasks = result["tasks"].set_index("task_id")
    assert result["success"] and (tasks.status == "done").all()
    assert (tasks.service_start_s >= tasks.release_s).all()


def test_knowing_the_requests_ahead_shortens_their_completion(tmp_path):
    """``vrp`` sends a vehicle east only at each release; the oracle's waits at the edge before each
    request: its service starts within seconds of the release."""
    oracle = drive(episode("vrp-oracle", tmp_path / "oracle"))
    vrp = drive(episode("vrp", tmp_path / "vrp"))
    assert oracle["success"] and vrp["success"]
    assert oracle["completion_mean_s"] < 0.75 * vrp["completion_mean_s"]
    waits = oracle["tasks"].set_index("task_id")
    assert (waits.service_start_s - waits.release_s).loc[["east", "south-east"]].max() <= 10.0


def test_without_future_requests_the_oracle_is_vrp(tmp_path):
    known = tuple(Task(t.task_id, t.edge, t.pos, t.service_s) for t in STREAM)
    oracle = drive(episode("vrp-oracle", tmp_path / "oracle", known))
    vrp = drive(episode("vrp", tmp_path / "vrp", known))
    assert oracle["tasks"].done_at_s.tolist() == vrp["tasks"].done_at_s.tolist()
