"""Ray without a shared file system: jobs carry their files by content, and a sweep on a two-node cluster
(its jobs on a node with a temporary folder of its own) gives the local backend's result files."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from pgmarl_sumo.runs.executor import open_work
from pgmarl_sumo.runs.ray_executor import pack
from pgmarl_sumo.runs.sumo_run import plan_jobs
from pgmarl_sumo.runs.sweep import cell_folder, load_sweep, run_sweep
from pgmarl_sumo.sumo.config import prepare

SWEEP = """
[axes]
scenarios = ["district10"]
strategies = ["hungarian-bfs-replan", "pgmarl"]
fleet = 2
tasks = 3

[options]
horizon_s = 300
episodes = 1
vtype_file = "fleet.add.xml"
"""


def _sweep(folder: Path, out: Path):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "fleet.add.xml").write_text('<additional><vType id="insp" vClass="delivery"/></additional>')
    (folder / "sweep.toml").write_text(SWEEP)
    return load_sweep(folder / "sweep.toml", out)


def test_a_packed_job_names_its_files_by_content_and_holds_no_path_of_the_work_folder(tmp_path):
    sweep = _sweep(tmp_path / "study", tmp_path / "out")
    (cell,) = sweep.cells
    work = open_work(sweep.out, resume=False)
    plan = plan_jobs(prepare(cell.cfg), work, work / "cells" / cell_folder(cell))
    contents: dict[str, bytes] = {}
    for job, key in zip(plan.jobs, plan.keys, strict=True):
        packed, layout = pack(job, key, contents)
        payload = pickle.dumps((packed, layout))
        for path in (work, tmp_path):  # the work folder, the study's own files
            assert str(path).encode() not in payload, path
        assert str(cell.cfg.scenario).encode() not in payload  # closures name their source file, no more
        assert packed.out_dir == f"scratch/{key}" and packed.sumocfg in layout
        assert all(name.startswith("inputs/") and ".." not in name for name in layout)
        if job.policy_file:  # the policy trained into the driver's work folder travels by content
            assert contents[layout[packed.policy_file]] == Path(job.policy_file).read_bytes()
    layouts = [pack(j, k, {})[1] for j, k in zip(plan.jobs, plan.keys, strict=True)]
    names = {Path(name).name for layout in layouts for name in layout}
    assert {"district10.sumocfg", "district10.net.xml", "district10.rou.xml", "fleet.add.xml"} <= names
    assert len(contents) == len({sha for layout in layouts for sha in layout.values()})  # each file once


@pytest.fixture(scope="module")
def two_nodes(tmp_path_factory):
    """A Ray cluster of a head that runs no job and a worker node with a temporary folder of its own."""
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    node_tmp = tmp_path_factory.mktemp("node-tmp")
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    cluster.add_node(num_cpus=2, env_vars={"TMPDIR": str(node_tmp)})
    ray.init(address=cluster.address, log_to_driver=False)
    yield node_tmp
    ray.shutdown()
    cluster.shutdown()


@pytest.mark.slow
def test_a_sweep_on_two_nodes_gives_the_local_result_files(tmp_path, two_nodes):
    local = run_sweep(_sweep(tmp_path / "a", tmp_path / "local"), progress=False, workers=2)
    remote = run_sweep(_sweep(tmp_path / "b", tmp_path / "remote"), backend="ray", progress=False)
    assert not local.errors and not remote.errors and len(local.episodes) == 2
    for name in ("episodes", "tasks", "trajectories", "closures"):
        assert getattr(local, name).to_csv() == getattr(remote, name).to_csv(), name
    assert not list(two_nodes.glob("pgmarl-sumo-job-*"))  # each runner removed its folder
    assert not (tmp_path / "remote" / "scratch").exists()  # nothing ran in the driver's folder
