"""Scale out across hosts (issue 7): the learner on one "host", a sim+policy pair on each of
two others, DDS discovery and data really crossing a network between them.

The "hosts" are three network namespaces this test creates (``ip netns add``, names with
this process's pid): ``L`` (learner host) holds a Linux bridge; ``A`` and ``B`` are each
joined to it by a veth pair, so the three form one L2 segment 10.77.0.0/24 that exists only
inside these namespaces (nothing is bridged or routed to a real interface). Each has ``lo``
up and 224.0.0.0/4 routed to its segment interface, and every ROS process runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (LOCALHOST would never leave a namespace) and a
Fast DDS profile with only a UDPv4 transport (``useBuiltinTransports=false``: no
shared-memory transport, which would otherwise carry data between processes of one machine
through the shared /dev/shm, whatever the network namespaces). The test checks that the
veth counters moved by at least the size of the transitions they had to carry.

A probe in each sim's host records what that sim published; the learner's final checkpoint
must hold every one of those training transitions exactly once, in each source's order.

Run from pytest inside tools/in_netns.sh (``make test``): ``unshare --net`` gives the test
process a new network namespace but keeps the machine's mount namespace, so ``ip netns add``
(a bind mount under /run/netns) works as root; all namespaces are removed at the end, also on
failure, and ones left by a killed earlier run (their pid is gone) are removed at start.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

import graph
import rosnet
from reliability import source_counts

from gtmbmf_ros.core.checkpoint import load_checkpoint
from gtmbmf_ros.core.results import read_csv
from gtmbmf_ros.launch import POLICY_SEED_DEFAULT, SEED_STRIDE

pytestmark = pytest.mark.ros
HERE = Path(__file__).resolve().parent
PREFIX = "gtmbmf-hosts-"
SUBNET = "10.77.0"
HOSTS = {"A": "/env0", "B": "/env1"}      # sim host -> the namespace of its pair
RUN = {**graph.FAST, "updates_per_step": 1, "model_updates_per_step": 1, "num_samples": 8,
       "total_steps": 400, "eval_every": 0}

UDP_ONLY_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udpv4_only</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="udpv4_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udpv4_only</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def ip(*args: str, check: bool = True) -> str:
    out = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and out.returncode:
        raise RuntimeError(f"ip {' '.join(args)}: {out.stderr.strip()}")
    return out.stdout


def _remove_stale() -> None:
    """Namespaces of an earlier run of this test whose process is gone."""
    for line in ip("netns", "list", check=False).splitlines():
        m = re.match(rf"({re.escape(PREFIX)}(\d+)-\w+)", line)
        if m and not Path(f"/proc/{m.group(2)}").exists():
            ip("netns", "del", m.group(1), check=False)


class Hosts:
    """Three network namespaces on one L2 segment (bridge in L, a veth to A and to B)."""

    def __init__(self) -> None:
        pid = os.getpid()
        self.ns = {h: f"{PREFIX}{pid}-{h}" for h in ("L", *HOSTS)}
        self.addr = {"L": f"{SUBNET}.1", "A": f"{SUBNET}.2", "B": f"{SUBNET}.3"}

    def create(self) -> None:
        L = self.ns["L"]
        for name in self.ns.values():
            ip("netns", "add", name)
            ip("-n", name, "link", "set", "lo", "up")
        ip("-n", L, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        ip("-n", L, "addr", "add", f"{self.addr['L']}/24", "dev", "br0")
        ip("-n", L, "link", "set", "br0", "up")
        ip("-n", L, "route", "add", "224.0.0.0/4", "dev", "br0")
        for h in HOSTS:
            port = f"veth{h}"            # L side of the pair, a bridge port
            ip("-n", L, "link", "add", port, "type", "veth", "peer", "name", "eth0",
               "netns", self.ns[h])
            ip("-n", L, "link", "set", port, "master", "br0")
            ip("-n", L, "link", "set", port, "up")
            ip("-n", self.ns[h], "addr", "add", f"{self.addr[h]}/24", "dev", "eth0")
            ip("-n", self.ns[h], "link", "set", "eth0", "up")
            ip("-n", self.ns[h], "route", "add", "224.0.0.0/4", "dev", "eth0")

    def interfaces(self, host: str) -> list[str]:
        return sorted(re.findall(r"^\d+: ([^:@]+)", ip("-n", self.ns[host], "-o", "link"),
                                 re.M))

    def port_bytes(self, host: str) -> dict[str, int]:
        """Counters of the bridge port that leads to ``host`` (seen from L)."""
        info = json.loads(ip("-n", self.ns["L"], "-s", "-j", "link", "show", f"veth{host}"))
        s = info[0]["stats64"]
        return {"rx_bytes": s["rx"]["bytes"], "tx_bytes": s["tx"]["bytes"],
                "rx_packets": s["rx"]["packets"], "tx_packets": s["tx"]["packets"]}

    def remove(self) -> None:
        for name in self.ns.values():
            ip("netns", "del", name, check=False)


@pytest.fixture
def hosts(ros_env):
    if os.geteuid() != 0:
        pytest.skip("creating network namespaces (ip netns add) needs root")
    _remove_stale()
    h = Hosts()
    try:
        h.create()
    except (RuntimeError, FileNotFoundError) as exc:
        h.remove()
        pytest.skip(f"cannot create network namespaces here: {exc}")
    try:
        yield h
    finally:
        for p, _ in reversed(ros_env.procs):   # the processes first, then their namespaces
            rosnet.kill_group(p)
        h.remove()
        left = [n for n in h.ns.values() if n in ip("netns", "list", check=False)]
        assert not left, f"network namespaces left behind: {left}"


def spawn_in(ros_env, hosts: Hosts, host: str, argv: list, env: dict, name: str):
    """``ip netns exec NS python ...`` (own process group; log file, killed on teardown)."""
    return ros_env._popen(["ip", "netns", "exec", hosts.ns[host], sys.executable,
                           *map(str, argv)], env, f"{host}-{name}")


def test_learner_and_two_sim_hosts(ros_env, hosts, tmp_path):
    assert hosts.interfaces("L") == ["br0", "lo", "vethA", "vethB"]
    assert hosts.interfaces("A") == hosts.interfaces("B") == ["eth0", "lo"]
    xml = tmp_path / "fastdds_udpv4_only.xml"
    xml.write_text(UDP_ONLY_XML)
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_DEFAULT_PROFILES_FILE": str(xml),
           "FASTRTPS_DEFAULT_PROFILES_FILE": str(xml)}
    before = {h: hosts.port_bytes(h) for h in HOSTS}

    params = {**RUN, "out_dir": str(tmp_path / "run")}
    learner = spawn_in(ros_env, hosts, "L", ["-m", "gtmbmf_ros.nodes.learner",
                                             *graph.ros_args({**params,
                                                              "sources": list(HOSTS.values())})],
                       env, "learner")
    probes = {}
    for i, (h, ns) in enumerate(HOSTS.items()):
        probes[h] = spawn_in(ros_env, hosts, h, [HERE / "ns_probe.py", tmp_path / f"{h}.json",
                                                 tmp_path / "stop", f"{ns}/transition"],
                             env, "probe")
        ros_env.wait_output(probes[h], "PROBE READY", 60)
        for node, seed in (("policy", {"policy_seed": POLICY_SEED_DEFAULT + i}),
                           ("sim", {"seed": i * SEED_STRIDE, "wait_for_recorder": True})):
            spawn_in(ros_env, hosts, h, ["-m", f"gtmbmf_ros.nodes.{node}",
                                         *graph.ros_args({**params, **seed}),
                                         "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"],
                     env, node)
    assert learner.wait(150) == 0, ros_env.all_output()
    (tmp_path / "stop").touch()
    for p in probes.values():
        assert p.wait(30) == 0, ros_env.all_output()
    after = {h: hosts.port_bytes(h) for h in HOSTS}

    # every training transition each host's sim published: in the buffer exactly once
    ckpt = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    buf = ckpt["agent"]["buffer"]["data"]
    rows = torch.cat([buf["obs"], buf["action"], buf["reward"].reshape(-1, 1),
                      buf["next_obs"]], 1).numpy()
    key, sent = {}, {}
    for h, ns in HOSTS.items():
        msgs = json.loads((tmp_path / f"{h}.json").read_text())[f"{ns}/transition"]
        assert [m["seq"] for m in msgs] == list(range(len(msgs))), f"probe on {h} missed some"
        sent[h] = [m for m in msgs if not m["eval"]]
        assert len(sent[h]) == RUN["total_steps"], h
        for i, m in enumerate(sent[h]):
            r = np.array(m["obs"] + m["action"] + [m["reward"]] + m["next_obs"], np.float32)
            assert r.tobytes() not in key
            key[r.tobytes()] = (h, i)
    hits = [key.get(r.tobytes()) for r in rows]
    assert None not in hits, "a buffer row no sim sent"
    assert Counter(hits) == Counter(key.values()), "not every transition exactly once"
    for h in HOSTS:
        assert [i for s, i in hits if s == h] == list(range(RUN["total_steps"])), h
    assert source_counts(ckpt) == {
        ns: {"train_episodes": 2, "train_steps": 400, "ingested": 400} for ns in HOSTS.values()}
    assert Counter(r["source"] for r in read_csv(tmp_path / "run" / "episodes.csv")) == \
        {ns: 2 for ns in HOSTS.values()}

    # the data crossed the veths: at least ~the transitions' payload came in from each host
    # (a transition is ~14 float64 = 112 data bytes plus its layout labels; 400 of them, each
    # its own RTPS packet), and learner_progress/actor_weights went out to it
    for h in HOSTS:
        rx = after[h]["rx_bytes"] - before[h]["rx_bytes"]
        tx = after[h]["tx_bytes"] - before[h]["tx_bytes"]
        pk = after[h]["rx_packets"] - before[h]["rx_packets"]
        print(f"host {h}: {rx} bytes / {pk} packets in, {tx} bytes out over veth{h}")
        assert pk >= RUN["total_steps"] and rx >= RUN["total_steps"] * 200, (h, before, after)
        assert tx >= RUN["total_steps"] * 50, (h, before, after)
