"""``vrp-oracle`` and ``vrp-centroids`` in the episode loop: served only from the release, waiting where
the plan or the history says."""

from __future__ import annotations

import numpy as np
import pytest
from fake_sim import FakeSim, lattice_network

from pgmarl_sumo.sumo.config import RunConfig, episode_jobs, prepare, request_history
from pgmarl_sumo.sumo.controlled import ControlledEpisode
from pgmarl_sumo.sumo.history import task_xy
from pgmarl_sumo.sumo.job import Job
from pgmarl_sumo.sumo.state import TaskStatus
from pgmarl_sumo.sumo.tasks import Task
from pgmarl_sumo.sumo_nets import scenario_path

OPEN_4X4 = ["....", "....", "....", "...."]
DEPOTS = (("1,0>1,1", 10.0), ("2,0>2,1", 10.0))
#: one task at the start near vehicle 0, then two far east released later: a fleet that knows of them
#: drives there before their release
STREAM = (Task("now", "1,1>1,2", 50.0, 10.0), Task("east", "0,3>1,3", 50.0, 10.0, release_s=70.0),
          Task("south-east", "2,3>3,3", 50.0, 10.0, release_s=150.0))


def episode(strategy, tmp_path, tasks=STREAM, history=(), **options) -> ControlledEpisode:
    net = lattice_network(OPEN_4X4)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=tuple(tasks), depots=DEPOTS,
              closures=(), static_closures=(), horizon_s=900, out_dir=str(tmp_path), objective="completion",
              history=tuple(history), **options)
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


def test_vehicles_without_a_task_wait_at_the_centres_of_past_requests(tmp_path):
    """History around the south-east corner: the idle vehicle drives there and waits; the request
    released there later is served sooner than by ``vrp``, whose vehicle waits where it was."""
    history = [Task(f"h{i}", edge, 50.0, 10.0) for i, edge in enumerate(["2,3>3,3", "3,3>3,2"] * 5)]
    tasks = (STREAM[0], STREAM[2])

    def at_centre(ep, t):
        if t == 100.0:
            ctl, seen = ep.controller, task_xy(ep.topology, tuple(history))
            assert np.linalg.norm(ctl.centres[:, None] - seen[None], axis=2).min(axis=1).max() < 1.0
            assert any(s in ctl.centre_arcs for s in ep.stations)  # a vehicle waits at a centre

    centroids = drive(episode("vrp-centroids", tmp_path / "c", tasks, history), at_centre)
    vrp = drive(episode("vrp", tmp_path / "vrp", tasks))
    assert centroids["success"]
    assert centroids["completion_mean_s"] < vrp["completion_mean_s"]
    blind = drive(episode("vrp-centroids", tmp_path / "none", tasks))  # no history: vrp's waits
    assert blind["tasks"].done_at_s.tolist() == vrp["tasks"].done_at_s.tolist()


def test_the_history_is_drawn_from_training_episodes_only(tmp_path):
    cfg = RunConfig(scenario=scenario_path("district10"), episodes=3, tasks=4, arrivals="poisson:30",
                    hotspots="2", strategies=("vrp", "vrp-centroids"))
    prepared = prepare(cfg)
    history = request_history(prepared)
    assert history == request_history(prepare(cfg)) and len(history) == 50 * 4
    tested = {(t.edge, t.pos, t.release_s) for _, tasks, _ in prepared.plans for t in tasks}
    assert not tested & {(t.edge, t.pos, t.release_s) for t in history}
    jobs, _ = episode_jobs(prepared, tmp_path, {})
    assert {j.strategy: bool(j.history) for j in jobs} == {"vrp": False, "vrp-centroids": True}
    more, _ = episode_jobs(prepare(RunConfig(**{**vars(cfg), "episodes": 6})), tmp_path, {})
    assert {j.history for j in more if j.history} == {history}  # the same whatever the test episodes


class RefusingSim(FakeSim):
    """Refuses the first route it is asked for towards ``edge``, as SUMO refuses one mid-junction."""

    def __init__(self, net, edge: str) -> None:
        super().__init__(net)
        self.edge, self.refused = edge, 0

    def set_route(self, vehicle: str, edges: list[str]) -> bool:
        if edges and edges[-1] == self.edge and not self.refused:
            self.refused += 1
            return False
        return super().set_route(vehicle, edges)


@pytest.mark.parametrize("strategy", ["vrp", "hungarian-bfs-replan"])
def test_a_route_sumo_refuses_is_dispatched_again_though_no_event_follows(strategy, tmp_path):
    """One request, the fleet idle: its only dispatch is refused once, and nothing else will happen
    before the horizon; the task is given again at the next step and served."""
    net = lattice_network(OPEN_4X4)
    task = Task("late", "2,3>3,3", 50.0, 10.0, release_s=60.0)
    job = Job(strategy=strategy, episode=0, seed=1, sumocfg="fake", tasks=(task,), depots=DEPOTS, closures=(),
              static_closures=(), horizon_s=900, out_dir=str(tmp_path), objective="completion")
    sim = RefusingSim(net, task.edge)
    result = drive(ControlledEpisode(job, sim=sim, network=net))
    assert sim.refused == 1
    assert result["success"] and result["tasks"].service_start_s.iloc[0] < 200.0
