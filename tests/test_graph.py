"""The node graph as real processes (`ros2 run`) on an isolated DDS domain.

One run of bridge_pass -> estimator + recorder on a smooth road at 2 m/s serves these checks:
the live f_cp is within 1 % of the FE f1, a fused bridge state follows the crossing live, the
bag holds exactly the messages published, and replay of that bag reproduces the live report.
The demo (a truck on a round of three bridges, GNSS only, a crack on one) is run end to end as well.
Both runs are background jobs (ros_helpers.background_fixture): started when the tests are
collected, each on a DDS domain of its own, they overlap the unit tests.
"""
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from ros_helpers import (ROOT, Proc, ProcGroup, background_fixture, domain_id, domains_in_use,
                         isolated_env, wait_for_line)

pytestmark = pytest.mark.ros


def _graph_run(work):
    reports = work / "live.jsonl"
    with ProcGroup(work) as group:
        # What a user watching live types (the real ros2cli where installed, else our launcher);
        # with its type, so that it subscribes before the estimator publishes (this topic is
        # volatile: a subscriber late on a loaded machine would miss the crossing's frequency).
        echo = group.ros2_run_plain(["ros2", "topic", "echo", "/cp/bridge_frequency",
                                     "std_msgs/msg/Float64", "--once"], "echo")
        recorder = group.ros2_run("cp_estimator", "recorder", "--ros-args", "-p", f"output_dir:={work}",
                                  "-p", "bag_name:=bag")
        estimator = group.ros2_run("cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={reports}")
        assert wait_for_line(estimator, "estimating CP response", 30), group.report()
        echo_state = group.ros2_run_plain(["ros2", "topic", "echo", "/cp/bridge_state", "--once"], "echo_state")
        # Discovery on a loaded machine can take seconds: list again as a user would.
        for _ in range(5):
            listing = subprocess.run(["ros2", "topic", "list"], capture_output=True, text=True,
                                     env=isolated_env(), timeout=60)
            if "/cp/crossing_report" in listing.stdout and "/vehicle/position" in listing.stdout:
                break
        sim = group.ros2_run("cp_sim", "bridge_pass", "--ros-args", "-p", "speed_mps:=2.0",
                             "-p", "roughness_class:=smooth", "-p", "real_time_factor:=2.0",
                             "-p", "approach_m:=4.0", "-p", "runout_m:=2.0", "-p", "min_subscribers:=2",
                             "-p", "wait_for_subscribers_s:=30.0")
        assert sim.wait(timeout=120) == 0, group.report()
        published = sim.last_json()
        for _ in range(100):
            if reports.exists() and reports.read_text().strip():
                break
            time.sleep(0.1)
        echo.wait(timeout=30)
        echoed = echo.stdout()
        echo_state.wait(timeout=30)
        echoed_state = echo_state.stdout()
        recorder.stop(grace=20)
        estimator.stop(grace=20)
        lines = [json.loads(line) for line in reports.read_text().splitlines() if line.strip()]
        live = [r for r in lines if r.get("kind") == "crossing"]
        states = [r for r in lines if r.get("kind") == "bridge_state"]
        with open(recorder.out_path) as fh:
            recorded = [json.loads(line) for line in fh if line.startswith("{")][-1]
        return dict(published=published, recorded=recorded, live=live, bag=work / "bag",
                    topics=listing.stdout.split(), echoed=echoed, lines=lines, states=states,
                    echoed_state=echoed_state)


def test_live_f_cp_within_1_percent_of_fe_f1(graph_run):
    f1 = graph_run["published"]["bridge_modes_hz"][0]
    (report,) = graph_run["live"]
    assert report["valid"], report
    assert abs(report["f_cp_hz"] - f1) / f1 < 0.01, (report["f_cp_hz"], f1)


def test_topics_can_be_listed_and_echoed(graph_run):
    for topic in ("/cp/bridge_frequency", "/cp/crossing_report", "/vehicle/body/imu", "/vehicle/position"):
        assert topic in graph_run["topics"]
    (report,) = graph_run["live"]
    echoed = float(graph_run["echoed"].split("data:")[1].split()[0])
    assert echoed == pytest.approx(report["f_cp_hz"], rel=1e-12)


def test_bridge_state_follows_the_crossing_live(graph_run):
    """The fused per-bridge state is published on /cp/bridge_state (what a user echoes) and
    written as the JSON line after the crossing's (contract v2)."""
    assert [r["kind"] for r in graph_run["lines"]] == ["crossing", "bridge_state"]
    (state,) = graph_run["states"]
    assert state["bridge_id"] == "sim_bridge" and state["n_crossings"] == 1
    # one crossing is not enough for a fused estimate: said so, not a number
    assert state["valid"] is False and state["f1_hz"] is None and state["reason"]
    assert "name: sim_bridge" in graph_run["echoed_state"], graph_run["echoed_state"]
    assert "key: n_crossings" in graph_run["echoed_state"], graph_run["echoed_state"]


def test_bag_holds_exactly_the_messages_published(graph_run):
    published = graph_run["published"]["published"]
    recorded = graph_run["recorded"]["counts"]
    for topic, count in published.items():
        assert recorded[topic] == count, (topic, recorded, published)
    assert recorded["/cp/crossing_report"] == 1


def test_replay_reproduces_the_live_report(graph_run):
    result = subprocess.run(["ros2", "run", "cp_estimator", "replay", str(graph_run["bag"]), "--json"],
                            capture_output=True, text=True, env=isolated_env(), timeout=120)
    assert result.returncode == 0, result.stderr
    offline = [r for r in (json.loads(line) for line in result.stdout.splitlines() if line.startswith("{"))
               if r.get("kind") == "crossing"]
    (live,) = graph_run["live"]
    (again,) = offline
    for key in ("crossing_index", "f_cp_hz", "f_axle_hz", "f_body_hz", "n_samples", "t_enter", "t_exit", "valid"):
        assert again[key] == live[key], (key, again[key], live[key])


graph_run = background_fixture("graph_run", _graph_run)


def _demo_run(work):
    """`scripts/demo.py --out WORK/try_K`: (returncode, stdout, stderr, out folder, the
    processes it left behind). The demo picks a random DDS domain of its own: one that another
    graph of this session uses (running meanwhile) is not kept, the demo is started again."""
    busy = {domain_id(), *domains_in_use()}
    left_by_retries = []     # a demo stopped with SIGINT must stop what it started, too
    for attempt in range(5):
        out = work / f"try_{attempt}"
        out.mkdir()
        demo = Proc([sys.executable, os.path.join(ROOT, "scripts", "demo.py"), "--out", str(out)],
                    isolated_env(), str(work), f"demo_{attempt}")
        while demo.p.poll() is None and "DDS domain" not in demo.stdout():
            time.sleep(0.05)
        domain = demo.stdout().split("DDS domain ")[-1].split(",")[0].split()[0]
        if domain.isdigit() and int(domain) in busy and demo.p.poll() is None:
            demo.stop(grace=20)      # SIGINT: the demo stops its processes
            left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
            for pid in left:         # fail the test below, but leave no process running
                with contextlib.suppress(ProcessLookupError):
                    os.kill(int(pid), signal.SIGKILL)
            left_by_retries += left
            continue
        try:
            rc = demo.wait(timeout=400)
            stdout, stderr = demo.stdout(), demo.stderr()
        finally:
            demo.stop(grace=20)
        (run_dir,) = list(out.iterdir())
        leftovers = subprocess.run(["pgrep", "-f", str(run_dir)], capture_output=True, text=True)
        return rc, stdout, stderr, out, " ".join(leftovers.stdout.split() + left_by_retries)
    raise AssertionError(f"the demo chose a DDS domain in use 5 times: {sorted(busy)}")


demo_run = background_fixture("demo_run", _demo_run, first=True)   # ~100 s: first


def test_demo_runs_end_to_end(demo_run):
    """make demo: a truck with unequal axles and a wrong registry entry drives a round of three
    bridges (10, 15, 25 m) twelve times, GNSS only; its self-calibration replaces the registry's
    tyre stiffnesses; one fused state and one alarm per bridge: the cracked 25 m bridge alone
    alarms; replay and fleet on the bag give the live node's states."""
    rc, stdout, stderr, out, leftovers = demo_run
    assert rc == 0, stdout[-3000:] + stderr[-3000:]
    assert "replay reproduces the live reports and fused states: yes" in stdout
    assert "fleet on the bag gives the same final states: yes" in stdout
    (run_dir,) = list(out.iterdir())
    lines = [json.loads(line) for line in (run_dir / "live_reports.jsonl").read_text().splitlines()]
    crossings = [r for r in lines if r["kind"] == "crossing"]
    states = [r for r in lines if r["kind"] == "bridge_state"]
    bridges = ("canal_10m", "river_15m", "rail_25m")
    assert len(crossings) == len(states) == 36
    assert {r["bridge_id"] for r in crossings} == set(bridges) and all(r["vehicle_id"] == "truck1" for r in crossings)
    assert all(r["vehicle_params"] == "registry" for r in crossings)
    # the calibration converges on the road between the bridges and is used from then on
    labels = [r["calibration"] for r in crossings]
    assert labels[0].startswith("nominal") and labels[-1].startswith("calibrated"), labels
    kt = crossings[-1]["cal_tyre_stiffness_rear_n_per_m"], crossings[-1]["cal_tyre_stiffness_rear_n_per_m_sigma"]
    assert abs(kt[0] - 4.5e6) < max(3 * kt[1], 0.05 * 4.5e6), kt      # truth 4.5, the registry's 3.9 MN/m
    # per bridge: the intact 25 m bridge within 1 % of FE, then its alarm; no alarm elsewhere
    rail = [s for s in states if s["bridge_id"] == "rail_25m"]
    intact = [s for s in rail[:8] if s["valid"]]
    assert intact and abs(intact[-1]["f1_hz"] - 3.393) / 3.393 < 0.01, intact[-1]
    assert not any(s["alarm"] for s in rail[:8]) and any(s["alarm"] for s in rail[8:])
    assert not any(s["alarm"] for s in states if s["bridge_id"] != "rail_25m")
    assert "The network after the round" in stdout
    assert (run_dir / "network.png").stat().st_size > 10_000
    assert (run_dir / "fleet" / "network.txt").exists()
    assert (run_dir / "bridge_state.json").exists()
    assert (run_dir / "bag" / "metadata.yaml").exists()
    assert leftovers == "", "the demo left processes behind"
