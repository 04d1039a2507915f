"""``vrp-sampled``: ``vrp`` planning phantoms drawn from the true arrival process; it serves only real
released requests."""

from __future__ import annotations

from test_informed_rows import STREAM, drive, episode

from pgmarl_sumo.sumo.state import TaskStatus
from pgmarl_sumo.sumo.tasks import Task

PROCESS = {"arrivals": "poisson:30", "hotspots": "1:300"}


def test_without_future_requests_it_is_vrp(tmp_path):
    known = tuple(Task(t.task_id, t.edge, t.pos, t.service_s) for t in STREAM)
    sampled = drive(episode("vrp-sampled", tmp_path / "s", known, **PROCESS))
    vrp = drive(episode("vrp", tmp_path / "vrp", known))
    assert sampled["tasks"].done_at_s.tolist() == vrp["tasks"].done_at_s.tolist()


def test_it_plans_phantoms_but_serves_only_released_requests(tmp_path):
    seen = []

    def check(ep, t):
        st, ctl = ep.state, ep.controller
        held = st.target[st.target >= 0]
        assert not (st.status[held] == TaskStatus.FUTURE).any(), t
        assert all(k < len(st.tasks) for seq in ctl.sequences.values() for k in seq)
        if ctl.phantom_posts:
            seen.append(dict(ctl.phantom_posts))

    result = drive(episode("vrp-sampled", tmp_path, **PROCESS), check)
    tasks = result["tasks"].set_index("task_id")
    assert result["success"] and (tasks.status == "done").all()
    assert (tasks.service_start_s >= tasks.release_s).all()
    assert seen  # the plan held phantoms while requests were still to come


def test_its_phantoms_come_from_its_own_generator(tmp_path):
    """The same job twice plays the same episode: the phantoms are seeded, not drawn from the episode's
    generator or the clock."""
    one = drive(episode("vrp-sampled", tmp_path / "a", **PROCESS))
    two = drive(episode("vrp-sampled", tmp_path / "b", **PROCESS))
    assert one["tasks"].done_at_s.tolist() == two["tasks"].done_at_s.tolist()
