"""``lfr sim`` planning (--scenario, --record, --force-decimation) and the simulators' shared
scenario start: what each process is told, when the run ends, and how each simulator turns the
shared Unix start into its own scenario time."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from services.common.settings import load_settings
from services.scenario import inputs_at, load_scenario, loop_phase_s
from services.sim_follower.launch import since_start_ns
from services.sim_follower.service import SimFollowerSettings
from services.sim_leptrino.sensor import not_gripped_before
from services.sim_leptrino.service import SimLeptrinoSettings
from services.vision.frames import SourceSpecError, _sim_offset_s, parse_source
from tools import sim as lfr_sim
from tools.sim import RECORDER, SIM_PIPELINE, plan

SIM_LEPTRINO = "socket://127.0.0.1:5760"
SIM_FOLLOWER = "socket://127.0.0.1:5770"
REPO = Path(__file__).resolve().parents[2]
SCENARIO3 = REPO / "config" / "scenarios" / "scenario3_obstacle.yaml"
LOOPING = REPO / "config" / "scenarios" / "sim_default.yaml"
S = 1_000_000_000
LAUNCH_NS = 1_700_000_000 * S


def env_of(processes: tuple[lfr_sim.Process, ...], name: str) -> dict[str, str]:
    """The environment a process is started with on top of the shared one (later wins)."""
    return dict(next(p for p in processes if p.name == name).env)


def test_the_pipeline_is_the_registrys_sim_services_devices_first() -> None:
    assert [p.name for p in SIM_PIPELINE] == [
        "sim_leptrino",
        "sim_follower",
        "leader_sensor",
        "vision",
        "gateway",
        "intention",
        "motion",
    ]
    assert [p.module for p in SIM_PIPELINE][:2] == [
        "services.sim_leptrino",
        "services.sim_follower",
    ]
    # Without options the devices listen on config/'s ports and the drivers dial them there.
    assert {p.name: dict(p.env) for p in SIM_PIPELINE if p.env} == {
        "sim_leptrino": {"SIM_LEPTRINO_PORT": "5760", "SIM_LEPTRINO_CONTROL_PORT": "5761"},
        "sim_follower": {"SIM_FOLLOWER_PORT": "5770"},
        "leader_sensor": {"LEADER_SENSOR_PORT": SIM_LEPTRINO},
        "vision": {"VISION_SOURCE": "sim:"},
        "gateway": {"GATEWAY_PORT_URL": SIM_FOLLOWER},
    }
    assert (RECORDER.name, RECORDER.module, RECORDER.env) == ("recorder", "services.recorder", ())


def test_without_options_the_pipeline_is_unchanged_and_runs_until_stopped() -> None:
    run = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS)
    assert run.processes == SIM_PIPELINE
    assert run.end_after_s is None and run.ready_by_s is None


def test_scenario_goes_to_all_three_simulators_with_one_start() -> None:
    start = LAUNCH_NS + 7 * S
    run = plan(SIM_PIPELINE, (SCENARIO3, load_scenario(SCENARIO3)), start, LAUNCH_NS)
    target = str(SCENARIO3.resolve())
    assert env_of(run.processes, "sim_leptrino") == {
        "SIM_LEPTRINO_PORT": "5760",
        "SIM_LEPTRINO_CONTROL_PORT": "5761",
        "SIM_LEPTRINO_SCENARIO": target,
        "SIM_LEPTRINO_SCENARIO_START_NS": str(start),
    }
    assert env_of(run.processes, "sim_follower") == {
        "SIM_FOLLOWER_PORT": "5770",
        "SIM_FOLLOWER_SCENARIO": target,
        "SIM_FOLLOWER_SCENARIO_START_NS": str(start),
    }
    # The pipeline's bare "sim:" is overridden, and the spec is one the vision service accepts.
    source = env_of(run.processes, "vision")["VISION_SOURCE"]
    assert source == f"sim:{target}?start_ns={start}"
    assert parse_source(source).integer("start_ns") == start
    # The drivers still dial the simulators.
    assert env_of(run.processes, "gateway") == {"GATEWAY_PORT_URL": SIM_FOLLOWER}


def test_non_looping_scenario_ends_the_run_after_its_end_plus_the_tail() -> None:
    scenario = load_scenario(SCENARIO3)
    run = plan(SIM_PIPELINE, (SCENARIO3, scenario), LAUNCH_NS + 7 * S, LAUNCH_NS, tail_s=1.5)
    assert run.ready_by_s == pytest.approx(7.0)
    assert run.end_after_s == pytest.approx(7.0 + scenario.duration_s + 1.5)
    explicit = plan(SIM_PIPELINE, (SCENARIO3, scenario), LAUNCH_NS + S, LAUNCH_NS, duration_s=3.0)
    assert explicit.end_after_s == 3.0


def test_looping_scenario_runs_until_stopped() -> None:
    run = plan(SIM_PIPELINE, (LOOPING, load_scenario(LOOPING)), LAUNCH_NS + S, LAUNCH_NS)
    assert run.end_after_s is None


def test_record_starts_the_recorder_first_labelled_with_the_scenario(tmp_path: Path) -> None:
    scenario = load_scenario(SCENARIO3)
    run = plan(SIM_PIPELINE, (SCENARIO3, scenario), LAUNCH_NS, LAUNCH_NS, record_dir=tmp_path)
    assert run.processes[0].module == RECORDER.module
    assert dict(run.processes[0].env) == {
        "RECORDER_SINK__DIRECTORY": str(tmp_path.resolve()),
        "RECORDER_SINK__LABEL": "scenario3_obstacle",
        "RECORDER_PROFILE": "sim",
    }
    assert (
        run.processes[1:]
        == plan(SIM_PIPELINE, (SCENARIO3, scenario), LAUNCH_NS, LAUNCH_NS).processes
    )
    bare = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS, record_dir=tmp_path)
    assert dict(bare.processes[0].env)["RECORDER_SINK__LABEL"] == "sim"


def test_viz_adds_the_viz_service_after_the_pipeline() -> None:
    run = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS, viz=True)
    assert run.processes[:-1] == SIM_PIPELINE
    assert (run.processes[-1].module, run.processes[-1].env) == ("services.viz", ())
    parser = argparse.ArgumentParser()
    lfr_sim.register(parser.add_subparsers())
    assert parser.parse_args(["sim", "--viz"]).viz
    assert not parser.parse_args(["sim"]).viz


def test_force_decimation_sets_the_leader_sensor_mean_mode() -> None:
    run = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS, force_decimation=12)
    assert env_of(run.processes, "leader_sensor") == {
        "LEADER_SENSOR_PORT": SIM_LEPTRINO,
        "LEADER_SENSOR_PROCESSING__DECIMATION": "12",
        "LEADER_SENSOR_PROCESSING__DECIMATION_MODE": "mean",
    }


def test_sched_fifo_reaches_the_force_path_and_the_devices_only() -> None:
    run = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS, sched_fifo=10)
    raised = {
        p.name: value
        for p in run.processes
        for key, value in p.env
        if key.endswith("_SCHED_FIFO_PRIORITY")
    }
    path = {"sim_leptrino", "sim_follower", "leader_sensor", "motion", "gateway"}
    assert raised == dict.fromkeys(path, "10")
    unset = plan(SIM_PIPELINE, None, LAUNCH_NS, LAUNCH_NS)
    assert not any(k.endswith("_SCHED_FIFO_PRIORITY") for p in unset.processes for k, _ in p.env)
    assert _sim_args("--sched-fifo", "10").sched_fifo == 10
    for bad in ("0", "100"):
        with pytest.raises(SystemExit):
            _sim_args("--sched-fifo", bad)


def test_cli_options_parse_and_reject_a_zero_decimation() -> None:
    parser = argparse.ArgumentParser()
    lfr_sim.register(parser.add_subparsers())
    args = parser.parse_args(["sim", "--scenario", "x.yaml", "--record", "out"])
    assert (args.scenario, args.record, args.force_decimation) == ("x.yaml", "out", 1)
    assert args.start_delay > 0 and args.duration is None
    with pytest.raises(SystemExit):
        parser.parse_args(["sim", "--force-decimation", "0"])


def _sim_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    lfr_sim.register(parser.add_subparsers())
    return parser.parse_args(["sim", *argv])


def test_endpoint_options_move_the_bus_and_every_device_port() -> None:
    args = _sim_args(
        "--zenoh-endpoint=tcp/127.0.0.1:7450",
        "--leptrino-port=6760",
        "--leptrino-control-port=6761",
        "--follower-port=6770",
    )
    ends = lfr_sim.endpoints_from_args(args)
    assert ends == lfr_sim.Endpoints("tcp/127.0.0.1:7450", 6760, 6761, 6770)
    processes = plan(lfr_sim.pipeline(ends), None, LAUNCH_NS, LAUNCH_NS).processes
    assert env_of(processes, "sim_leptrino") == {
        "SIM_LEPTRINO_PORT": "6760",
        "SIM_LEPTRINO_CONTROL_PORT": "6761",
    }
    assert env_of(processes, "sim_follower") == {"SIM_FOLLOWER_PORT": "6770"}
    assert env_of(processes, "leader_sensor") == {"LEADER_SENSOR_PORT": "socket://127.0.0.1:6760"}
    assert env_of(processes, "gateway") == {"GATEWAY_PORT_URL": "socket://127.0.0.1:6770"}
    # Every child connects to the launcher's endpoint, whatever the caller's environment says.
    env = lfr_sim.child_env(
        {"LFR_ZENOH__CONNECT": '["tcp/10.0.0.1:7447"]', "HOME": "/h"}, "cfg", "r2", ends.zenoh
    )
    assert env["LFR_ZENOH__CONNECT"] == '["tcp/127.0.0.1:7450"]'
    assert (env["LFR_CONFIG_DIR"], env["LFR_ROBOT_ID"], env["HOME"]) == ("cfg", "r2", "/h")


def test_the_endpoint_defaults_are_the_simulators_own_and_their_env_names_move_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ends = lfr_sim.endpoints_from_args(_sim_args())
    assert ends == lfr_sim.DEFAULT_ENDPOINTS
    leptrino = load_settings(SimLeptrinoSettings, "sim_leptrino", REPO / "config/sim_leptrino.yaml")
    follower = load_settings(SimFollowerSettings, "sim_follower", REPO / "config/sim_follower.yaml")
    assert (leptrino.port, leptrino.control_port) == (ends.leptrino, ends.leptrino_control)
    assert follower.port == ends.follower
    moved = lfr_sim.pipeline(lfr_sim.Endpoints("tcp/127.0.0.1:7450", 6760, 6761, 6770))
    for name, value in (
        *env_of(moved, "sim_leptrino").items(),
        *env_of(moved, "sim_follower").items(),
    ):
        monkeypatch.setenv(name, value)
    leptrino = load_settings(SimLeptrinoSettings, "sim_leptrino", REPO / "config/sim_leptrino.yaml")
    follower = load_settings(SimFollowerSettings, "sim_follower", REPO / "config/sim_follower.yaml")
    assert (leptrino.port, leptrino.control_port, follower.port) == (6760, 6761, 6770)


@pytest.mark.parametrize("bad", ["0", "65536", "x"])
def test_a_port_outside_1_to_65535_is_refused(bad: str) -> None:
    with pytest.raises(SystemExit):
        _sim_args("--follower-port", bad)


def test_run_rejects_a_missing_scenario_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = argparse.ArgumentParser()
    lfr_sim.register(parser.add_subparsers())
    args = parser.parse_args(["sim", "--scenario", str(tmp_path / "none.yaml")])
    assert args.func(args) == 2
    assert "none.yaml" in capsys.readouterr().err


# --- the simulators' scenario clocks --------------------------------------------------------


def test_camera_offset_counts_from_the_shared_start_or_the_loop_phase() -> None:
    scenario = load_scenario(SCENARIO3)
    wall = LAUNCH_NS + 2_500_000_000
    assert _sim_offset_s(scenario, LAUNCH_NS, wall) == pytest.approx(2.5)
    assert _sim_offset_s(scenario, wall + 3 * S, wall) == pytest.approx(-3.0)
    looping = load_scenario(LOOPING)
    assert _sim_offset_s(looping, None, wall) == pytest.approx(loop_phase_s(looping, wall))


@pytest.mark.parametrize("bad", ["sim:x.yaml?start_ns=1.5e18", "sim:x.yaml?start_ns=soon"])
def test_camera_start_must_be_an_integer(bad: str) -> None:
    with pytest.raises(SourceSpecError, match="start_ns"):
        parse_source(bad)


def test_follower_world_time_counts_from_the_shared_start_or_the_loop_phase() -> None:
    scenario = load_scenario(SCENARIO3)
    assert since_start_ns(scenario, LAUNCH_NS, LAUNCH_NS + 4 * S) == 4 * S
    assert since_start_ns(scenario, LAUNCH_NS + S, LAUNCH_NS) == -S  # still to come
    looping = load_scenario(LOOPING)
    wall = LAUNCH_NS + 123_456_789
    assert since_start_ns(looping, None, wall) == round(loop_phase_s(looping, wall) * 1e9)


def test_before_the_start_nobody_grips_then_the_scenario_plays_from_zero() -> None:
    scenario = load_scenario(SCENARIO3)  # its first segment already pushes 12 N forward
    lead = not_gripped_before(scenario, 2.0)
    assert inputs_at(lead, 0.0).force_n == (0.0, 0.0, 0.0)
    assert inputs_at(lead, 1.99).force_n == (0.0, 0.0, 0.0)
    for t_s in (0.0, 5.0, 12.5, 21.0):
        assert inputs_at(lead, 2.0 + t_s).force_n == inputs_at(scenario, t_s).force_n
        assert inputs_at(lead, 2.0 + t_s).label == inputs_at(scenario, t_s).label
    assert lead.duration_s == pytest.approx(scenario.duration_s + 2.0)
