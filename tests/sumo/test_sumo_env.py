"""SumoFleetEnv: PettingZoo's own checkers (warnings are errors) and what an agent sees and is paid."""

import shutil
import subprocess
import sys
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from pgmarl_sumo import SumoFleetEnv
from pgmarl_sumo.core.rewards import RewardConfig
from pgmarl_sumo.core.topology import STAY
from pgmarl_sumo.sumo.config import RunConfig
from pgmarl_sumo.sumo.env import OBS_NVEC
from pgmarl_sumo.sumo.routes import TurnRouter
from pgmarl_sumo.sumo.state import TaskStatus
from pgmarl_sumo.sumo_nets import scenario_path

pytestmark = pytest.mark.filterwarnings("error")

SMALL = RunConfig(scenario=scenario_path("district10"), fleet=3, tasks=4, horizon_s=300.0)


def test_parallel_api():
    env = SumoFleetEnv(SMALL)
    parallel_api_test(env, num_cycles=200)
    env.close()


def test_parallel_seed():
    # two envs side by side in one process: SUMO in a child process each
    parallel_seed_test(lambda: SumoFleetEnv(SMALL, own_process=True), num_cycles=50)


def test_two_libsumo_envs_cannot_share_the_process():
    a, b = SumoFleetEnv(SMALL), SumoFleetEnv(SMALL)
    a.reset(seed=0)
    with pytest.raises(RuntimeError, match="own_process=True"):
        b.reset(seed=0)
    a.close()
    b.reset(seed=0)  # free again
    b.close()


def _play(env, seed, policy):
    """One episode; returns per step (obs, rewards, infos) and the episode's record."""
    obs, infos = env.reset(seed=seed)
    trace = [(obs, {}, infos)]
    while env.agents:
        obs, rewards, _, _, infos = env.step({a: policy(obs[a], infos[a]) for a in env.agents})
        trace.append((obs, rewards, infos))
    return trace, env.result


def test_observations_masks_and_rewards_match_the_episode():
    env = SumoFleetEnv(SMALL)
    trace, result = _play(env, 3, lambda o, i: STAY)  # stay: every choice is the broadcast hop
    acting = [(o[a], i[a]) for o, _, i in trace for a in i if i[a]["acting"]]
    assert acting, "no agent ever decided"
    for o, info in acting:
        assert o.dtype == np.int64 and o.shape == OBS_NVEC.shape
        assert env.observation_space("agent_0").contains(o)
        # the signs are those the state index encodes, and a move the mask allows is a compass move
        assert (o[0] // 16) == o[1] * 3 + o[2]
        assert info["action_mask"].dtype == np.int8 and info["action_mask"][STAY] == 0
        assert info["action_mask"][:4].any()
    waiting = [(o[a], i[a]) for o, _, i in trace for a in i if not i[a]["acting"]]
    assert all(not o.any() and i["action_mask"].tolist() == [0, 0, 0, 0, 1] for o, i in waiting)
    # one task reward per service, in the reward terms of the vehicle that served it
    task_paid = sum(i[a]["reward_terms"]["task"] for _, _, i in trace for a in i)
    assert task_paid == pytest.approx(result["tasks_done"] * SMALL.rewards.task)
    conflict_paid = sum(i[a]["reward_terms"]["conflict"] for _, _, i in trace for a in i)
    assert conflict_paid == pytest.approx(result["conflicts"] * SMALL.rewards.collision)
    travel = sum(i[a]["reward_terms"]["travel"] for _, _, i in trace[1:] for a in i)
    assert travel < 0
    assert all(i[a]["reward_terms"]["shaping"] == 0 for _, _, i in trace for a in i)  # not asked for
    assert sum(r for _, rw, _ in trace for r in rw.values()) == pytest.approx(
        task_paid + conflict_paid + travel)
    # following the hop every time, the fleet serves tasks
    assert result["tasks_done"] > 0
    env.close()


@pytest.mark.parametrize("form", ["paper", "ng"])
def test_the_shaping_pays_each_decision_its_progress_in_free_flow_seconds(form):
    """Each payment against distances this test reads off its own free-flow router: η and γ used, d′ to
    the target held at the decision, d′ = 0 when a service ends, and the trajectory left as it was."""
    eta = 2.0
    cfg = replace(SMALL, sumo_shaping=form, rewards=replace(RewardConfig(), eta=eta))
    gamma = 1.0 if form == "paper" else cfg.rewards.gamma
    env = SumoFleetEnv(cfg)
    obs, infos = env.reset(seed=3)
    router = TurnRouter(env.episode.closures.truth, "traveltime")
    st = env.episode.state
    legs, paid, expected, ends = {}, [], [], 0

    def distance(target, v):
        return router.costs_to(target)[st.arc[v]]

    def start_legs():
        for v, a in enumerate(env.possible_agents):
            if a in infos and infos[a]["acting"]:
                legs[v] = (int(st.task_arc[st.target[v]]), distance(int(st.task_arc[st.target[v]]), v))

    start_legs()
    steps = 0
    while env.agents:
        steps += 1
        if steps == 5:  # a vehicle with an open decision is lost (as when SUMO removes it): its leg ends
            import libsumo

            v = next(iter(legs))
            libsumo.vehicle.unsubscribe(st.vehicles[v])
            env.episode.lose(v)
        obs, rewards, terms, _, infos = env.step({a: STAY for a in env.agents})
        for v, a in enumerate(env.possible_agents):
            if a not in infos:
                continue
            due = 0.0
            if v in legs and (infos[a]["subtask_done"] or terms[a]):
                due, ends = eta * legs.pop(v)[1], ends + 1
            if v in legs and infos[a]["acting"]:
                target, d = legs[v]
                due += eta * (d - gamma * distance(target, v))
            paid.append(infos[a]["reward_terms"]["shaping"])
            expected.append(due)
        start_legs()
    assert ends > 0 and sum(expected) > 0 and st.lost.sum() == 1
    np.testing.assert_allclose(paid, expected, rtol=1e-9, atol=1e-9)
    env.close()


@pytest.mark.parametrize(("fraction", "alone"), [(0.9, "slow"), (0.1, "halting")])
def test_the_congested_bits_are_the_exits_traffic_in_the_last_step(fraction, alone):
    """Per compass exit of the deciding junction: a halting vehicle on it, or a mean speed under the
    env's fraction of its first lane's limit, read from SUMO itself; no exit, no bit. Each fraction
    meets exits where one of the two rules alone sets the bit."""
    import libsumo

    env = SumoFleetEnv(replace(SMALL, demand=3.0, horizon_s=600.0), congested_fraction=fraction)
    obs, infos = env.reset(seed=4)
    topo, ctrl = env.episode.topology, env.episode.controller
    seen = Counter()  # which rule alone sets an exit's bit, both, or neither
    while env.agents:
        for a in env.agents:
            if not infos[a]["acting"]:
                continue
            u = ctrl.requests[env.possible_agents.index(a)][0]
            expected = []
            for arc in topo.dir_arc[u]:
                if arc < 0:
                    expected.append(0)
                    continue
                edge = topo.arc_ids[arc]
                halting = libsumo.edge.getLastStepHaltingNumber(edge) > 0
                limit = libsumo.lane.getMaxSpeed(f"{edge}_0")
                slow = libsumo.edge.getLastStepMeanSpeed(edge) < fraction * limit
                seen[("both" if slow else "halting") if halting else ("slow" if slow else "free")] += 1
                expected.append(int(halting or slow))
            assert obs[a][11:15].tolist() == expected
        obs, _, _, _, infos = env.step({a: STAY for a in env.agents if infos[a]["acting"]})
    assert seen[alone] > 0 and seen["free"] > 0, seen
    env.close()


def test_actions_steer_the_vehicles():
    """Always the first allowed move differs from always the hop: the actions reach SUMO."""
    env = SumoFleetEnv(SMALL)
    _, hop = _play(env, 5, lambda o, i: STAY)
    _, first = _play(env, 5, lambda o, i: int(np.flatnonzero(i["action_mask"])[0]))
    assert (hop["distance_m"], hop["decisions"]) != (first["distance_m"], first["decisions"])
    env.close()


def test_bad_actions_are_refused():
    env = SumoFleetEnv(SMALL)
    _, infos = env.reset(seed=0)
    deciding = next(a for a in env.agents if infos[a]["acting"])
    with pytest.raises(ValueError, match="not an action"):
        env.step({a: 7 if a == deciding else STAY for a in env.agents})
    with pytest.raises(ValueError, match="must decide"):
        env.step({})
    with pytest.raises(ValueError, match="not a live agent"):
        env.step({"agent_99": 0})
    env.close()


def test_state_holds_every_vehicle_and_task_where_sumo_has_them():
    """Each step: every fleet vehicle's row is its place as SUMO reports it (edge and position, or the
    junction it crosses), its target and status; every task not done has a valid slot on its edge,
    every done one an empty slot; the known closures follow; the shape never changes."""
    import libsumo

    from pgmarl_sumo.sumo.env import TASK_COLUMNS, VEHICLE_COLUMNS, VehicleStatus

    env = SumoFleetEnv(SMALL)
    assert not env.state().any() and env.state().shape == env.state_space.shape
    obs, infos = env.reset(seed=3)
    topo, st = env.episode.topology, env.episode.state
    n, m = st.n, len(st.tasks)
    assert env.state_space.shape == (1 + n * len(VEHICLE_COLUMNS) + m * len(TASK_COLUMNS) + topo.n_arcs,)
    seen = Counter()
    while env.agents:
        state = env.state()
        assert env.state_space.contains(state)
        assert state[0] == pytest.approx(libsumo.simulation.getTime() - env.episode.job.begin_s)
        vehicles = state[1:1 + n * 5].reshape(n, 5)
        tasks = state[1 + n * 5:1 + n * 5 + m * 4].reshape(m, 4)
        on_road = set(libsumo.vehicle.getIDList())
        for v, (arc, junction, fraction, target, status) in enumerate(vehicles):
            vid = st.vehicles[v]
            assert target == st.target[v]
            if vid not in on_road:
                assert status in (VehicleStatus.PENDING, VehicleStatus.LOST) and arc == junction == -1
                continue
            road = libsumo.vehicle.getRoadID(vid)
            if road.startswith(":"):  # crossing a junction: its id is the internal edge's prefix
                seen["junction"] += 1
                assert arc == -1 and topo.node_ids[int(junction)] == road[1:].rpartition("_")[0]
            elif road:
                seen["edge"] += 1
                assert topo.arc_ids[int(arc)] == road and junction == -1
                along = libsumo.vehicle.getLanePosition(vid) / topo.arc_length[int(arc)]
                assert fraction == pytest.approx(along, abs=1e-5)
            seen[VehicleStatus(int(status)).name] += 1
            assert (status == VehicleStatus.IDLE) == (st.target[v] < 0)
        for k, (valid, arc, fraction, vehicle) in enumerate(tasks):
            task = st.tasks[k]
            if st.status[k] == TaskStatus.DONE:
                assert (valid, arc, fraction, vehicle) == (0, -1, 0, -1)
                seen["done"] += 1
            else:
                assert valid == 1 and topo.arc_ids[int(arc)] == task.edge and vehicle == st.task_vehicle[k]
                assert fraction == pytest.approx(task.pos / topo.arc_length[int(arc)], abs=1e-5)
        np.testing.assert_array_equal(state[1 + n * 5 + m * 4:], topo.closed)
        obs, _, _, _, infos = env.step({a: STAY for a in env.agents if infos[a]["acting"]})
    assert seen["edge"] and seen["junction"] and seen["done"] and seen["DRIVING"] and seen["SERVING"], seen
    env.close()


def test_duration_s_is_the_simulated_time_since_each_agents_last_action():
    import libsumo

    env = SumoFleetEnv(SMALL)
    obs, infos = env.reset(seed=1)
    acted = dict.fromkeys(env.possible_agents, env.episode.job.begin_s)
    durations = []
    while env.agents:
        now = libsumo.simulation.getTime()
        for a in env.agents:
            assert infos[a]["duration_s"] == pytest.approx(now - acted[a])
            if infos[a]["acting"]:
                durations.append(infos[a]["duration_s"])
        actions = {a: STAY for a in env.agents if infos[a]["acting"]}
        acted.update(dict.fromkeys(actions, now))
        obs, _, _, _, infos = env.step(actions)
    assert len(durations) > 5 and min(durations) >= 0 and max(durations) > 10, durations
    env.close()


def test_a_masked_action_drives_the_broadcast_hop():
    """Random actions, once as drawn and once with every masked action replaced by stay (the hop): the
    same episode. The mask never allows stay to a deciding agent, and allows only existing exits."""

    def play(keep_masked: bool):
        env = SumoFleetEnv(SMALL)
        rng = np.random.default_rng(7)
        obs, infos = env.reset(seed=2)
        masked = 0
        while env.agents:
            actions = {}
            for a in env.agents:
                if infos[a]["acting"]:
                    mask = infos[a]["action_mask"]
                    u = env.episode.controller.requests[env.possible_agents.index(a)][0]
                    assert mask[STAY] == 0 and all(env.episode.topology.dir_arc[u][d] >= 0
                                                   for d in np.flatnonzero(mask))
                    act = int(rng.integers(5))
                    masked += not mask[act]
                    actions[a] = act if keep_masked or mask[act] else STAY
            obs, _, _, _, infos = env.step(actions)
        env.close()
        return masked, {k: env.result[k] for k in ("tasks_done", "makespan_s", "distance_m", "decisions")}

    (masked, drawn), (_, replaced) = play(True), play(False)
    assert masked > 0 and drawn == replaced


def test_the_episode_option_plays_the_runs_own_episode(tmp_path):
    """The env, every agent staying (the hop) with the yielding rule, reproduces ``run``'s ``nexthop`` on its
    episode 1: the same tasks, depots, SUMO seed and driving (``decisions``, the counter of routing
    choices, is not compared)."""
    from pgmarl_sumo.sumo.config import episode_jobs, prepare
    from pgmarl_sumo.sumo.controlled import ControlledEpisode

    cfg = replace(SMALL, seed=4)
    env = SumoFleetEnv(cfg, yielding=True)
    env.reset(options={"episode": 1})
    job_env = env.episode.job
    while env.agents:
        env.step({a: STAY for a in env.agents})
    result = env.result
    env.close()
    prepared = prepare(replace(cfg, strategies=("nexthop",), episodes=2))
    job = episode_jobs(prepared, tmp_path, {})[0][1]
    assert (job.tasks, job.depots, job.seed) == (job_env.tasks, job_env.depots, job_env.seed)
    (tmp_path / job.out_dir).mkdir(parents=True)
    run = ControlledEpisode(job).run()
    keys = ("tasks_done", "makespan_s", "distance_m", "conflicts", "success")
    assert {k: result[k] for k in keys} == {k: run[k] for k in keys}
    assert result["trajectories"].empty and not run["trajectories"].empty, "the env samples no trajectories"
    for options, match in (({"episode": -1}, "not an episode index"), ({"episode": True}, "episode"),
                           ({"episode": "1"}, "episode")):
        with pytest.raises(ValueError, match=match):
            env.reset(options=options)


def test_rgb_array_frames_show_the_fleet_moving():
    env = SumoFleetEnv(SMALL, render_mode="rgb_array", frame_px=320)
    assert env.metadata["render_modes"] == ["ansi", "rgb_array", "human"]
    obs, infos = env.reset(seed=0)
    first = env.render()
    assert first.shape == (320, 320, 3) and first.dtype == np.uint8
    for _ in range(5):
        obs, _, _, _, infos = env.step({a: STAY for a in env.agents if infos[a]["acting"]})
    later = env.render()
    assert later.shape == first.shape and (later != first).any()
    red = (later[..., 0] > 200) & (later[..., 1] < 60) & (later[..., 2] < 60)
    assert red.any(), "the scenario's closed edges are drawn red"
    env.render_mode = "ansi"
    assert env.render().startswith("t=")
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        SumoFleetEnv(SMALL, render_mode="video")


def test_human_render_mode_refuses_without_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(ValueError, match="xvfb-run"):
        SumoFleetEnv(SMALL, render_mode="human")


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (Debian package xvfb)")
def test_human_render_mode_opens_sumo_gui_under_xvfb():
    """sumo-gui through traci on a virtual display, warnings as errors: the episode runs to its end."""
    code = ("from pgmarl_sumo import RunConfig, SumoFleetEnv\n"
            "env = SumoFleetEnv(RunConfig(scenario='district10', fleet=2, tasks=2, horizon_s=120), "
            "render_mode='human')\n"
            "obs, infos = env.reset(seed=0)\n"
            "assert env.episode.sim.gui and env.render() is None\n"
            "while env.agents:\n"
            "    obs, r, te, tr, infos = env.step({a: 4 for a in env.agents})\n"
            "print('steps done', env.result['decisions'] >= 0)\n"
            "env.close()\n")
    out = subprocess.run(["xvfb-run", "-a", sys.executable, "-W", "error", "-c", code], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0 and "steps done True" in out.stdout, out.stderr[-2000:]
