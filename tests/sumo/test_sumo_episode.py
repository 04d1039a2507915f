"""Pieces of the SUMO worker that need no simulation."""

from pgmarl_sumo.sumo.job import Job, sumo_command
from pgmarl_sumo.sumo.sim_outputs import count_ssm_conflicts


def test_ssm_conflicts_are_counted_from_the_ssm_file(tmp_path):
    path = tmp_path / "ssm.xml"
    path.write_text('<SSMLog><conflict ego="insp0" foe="a"/><conflict ego="insp1" foe="b"/></SSMLog>')
    assert count_ssm_conflicts(path) == 2
    assert count_ssm_conflicts(tmp_path / "absent.xml") == 0


def test_command_asks_sumo_for_collisions_ssm_and_the_seed(tmp_path):
    job = Job(strategy="greedy", episode=0, seed=42, sumocfg="x.sumocfg", tasks=(),
              depots=(("e", 1.0), ("f", 2.0)), closures=(), static_closures=(), horizon_s=100,
              out_dir=str(tmp_path))
    cmd = sumo_command(job)
    opts = dict(zip(cmd[0::2], cmd[1::2], strict=False))
    assert opts["--seed"] == "42" and opts["-c"] == "x.sumocfg"
    assert opts["--collision.action"] == "warn" and opts["--collision.check-junctions"] == "true"
    assert opts["--device.ssm.explicit"] == "insp0,insp1"
    assert opts["--device.ssm.file"] == str(tmp_path.resolve() / "ssm.xml")


def test_demand_scales_the_background_traffic_through_sumo(tmp_path):
    job = Job(strategy="greedy", episode=0, seed=1, sumocfg="x.sumocfg", tasks=(), depots=(("e", 1.0),),
              closures=(), static_closures=(), horizon_s=100, out_dir=str(tmp_path), demand=3.0)
    cmd = sumo_command(job)
    assert cmd[cmd.index("--scale") + 1] == "3"
    assert "--scale" not in sumo_command(Job(**{**job.__dict__, "demand": 1.0}))
