"""What every node declares: the config fields it reads and its node-only parameters.

The single declaration of each node-only parameter (name, type, default, text, range,
read-only). ``gtmbmf_ros.nodes.params`` turns these into ROS parameter descriptors; the
ROS-free launcher routes ``--set`` values and validates params files with them; the doc
generator writes the README tables from them. Plain Python (never imports rclpy).

A node declares its parameters with::

    declare_config(self, self.cfg, NODES["sim"].config)     # the shared config fields
    self.params = declare_node_params(self, SIM_PARAMS)      # its node-only ones

and a new node-only parameter is one line in the node's tuple below.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

from ..bags import DEFAULT_TOPICS
from .spec import ParamSpec

ALL_CONFIG = None   # NodeSpec.config: the node declares every config field


def _spec(node: str, name: str, type_: type, default, doc: str, lo=None, hi=None,
          read_only: bool = False, choices: tuple | None = None) -> ParamSpec:
    return ParamSpec(node, name, type_, default, doc, lo, hi, choices, read_only)


_sim = partial(_spec, "sim")
SIM_CONFIG = ("env_id", "seed", "total_steps", "eval_every", "eval_episodes")
SIM_PARAMS = (
    _sim("lockstep", bool, True, "Advance only when the command for the current observation "
         "arrived (off: real-time at control_rate, zero-order hold).", read_only=True),
    _sim("publish_clock", bool, True, "Publish /clock with the sim time of each step so "
         "use_sim_time nodes (and bag timestamps) follow the simulation."),
    _sim("control_rate", float, 20.0, "Real-time mode: env steps per second (Hz).",
         0.1, 10_000.0, read_only=True),
    _sim("max_lag", int, 1, "Lockstep: publish the next observation only while the learner "
         "is at most this many training transitions behind.", 0, 1_000_000),
    _sim("wait_for_learner", bool, True, "Lockstep: apply max_lag. Real time: take the first "
         "step only once every learner this sim feeds (each node publishing its "
         "learner_progress) subscribes to transition and has reported (logged every 10 s while "
         "waiting), hold while none listens, and follow a learner that comes back with fewer "
         "transitions, so it gets every one from seq 0 and the run ends. Off: run without a "
         "learner, e.g. to record a fixed policy."),
    _sim("wait_for_recorder", bool, False, "Do not start until a node named 'recorder' "
         "subscribes to every topic this sim publishes (record:=true sets it), so the bags "
         "hold the run from its first step.", read_only=True),
    _sim("resync_after", float, 5.0, "Lockstep: if the learner's progress has not moved for "
         "this many seconds while the sim waits, accept the loss (counted) and go on, so a "
         "restarted learner never deadlocks the loop. Real time: once the run is complete "
         "here and the learner, short of what was sent, has not moved for this long, follow "
         "its count and run the missing steps.", 0.1, 3600.0),
    _sim("resend_after", float, 0.5, "Lockstep: re-publish the observation when no command "
         "came for this many seconds (lost message, restarted policy).", 0.01, 60.0),
)

_policy = partial(_spec, "policy")
POLICY_CONFIG = ("env_id",)
POLICY_PARAMS = (
    _policy("explore", bool, True, "Exploration noise (and the random phase) on training "
            "episodes; evaluation episodes always act deterministically."),
    _policy("policy_seed", int, 12345, "Seed of the exploration noise.", 0, 2**31 - 1,
            read_only=True),
    _policy("wait_for_weights", bool, True, "Answer no observation before the learner's actor "
            "arrived (transient-local, it can take seconds after a restart); the sim re-sends "
            "the observation, so the loop waits instead of acting at random. Off: uniformly "
            "random actions until then."),
)

_learner = partial(_spec, "learner")
LEARNER_PARAMS = (
    _learner("sources", tuple, ("",), "Namespaces of the sim+policy pairs to learn from, e.g. "
             "[/env0, /env1]; '' is this node's own namespace (relative topics).",
             read_only=True),
    _learner("weights_every", int, 10, "Publish the actor every this many updates (and at "
             "every stage change).", 1, 1_000_000),
    _learner("decoupled", bool, False, "Train at the learner's own pace (real-time sims, "
             "robots): every transition goes into the buffer on arrival, updates run "
             "continuously, at most one update() (updates_per_step gradient steps) per "
             "training transition. Off: one update() per training transition in arrival "
             "order, the in-process trainer's algorithm (lockstep sims).", read_only=True),
    _learner("weights_period_s", float, 1.0, "decoupled: publish the actor at least this "
             "often while updates run (when weights_every updates take longer).",
             0.01, 3600.0),
    _learner("plan_async", bool, False, "decoupled: imitation labels come from a planner on "
             "a second thread (copies of the networks, refreshed between updates), so an "
             "update() never waits for a plan; the actor fits the newest label_memory plans "
             "(plan_every does not apply). For a CPU with a core to spare or a GPU; not "
             "reproducible to the bit. Needs decoupled: true (lockstep: plan_overlap, the planner "
             "on a thread one call late, reproducibly).", read_only=True),
    _learner("max_owed_updates", int, 1000, "decoupled: at most this many update() calls may "
             "be owed to transitions received; beyond that the excess is forgiven (never run, "
             "counted as forgiven_updates in learner_status), so a learner slower than the "
             "robot trails it by a bounded amount and stops soon after it. 0: no cap (every "
             "transition gets its update, however late).", 0, 1_000_000_000),
    _learner("status_period", float, 1.0, "Seconds between learner_status messages (also the "
             "learner_progress heartbeat).", 0.05, 3600.0),
    _learner("prefill_bags", tuple, (), "Bag folders whose training transitions pre-fill the "
             "replay buffer at start (validated against msg_schemas).", read_only=True),
    _learner("inbox_size", int, 100_000, "Transitions that may wait for the training thread; "
             "beyond that they are dropped and counted (real-time sims; lockstep sims are held "
             "back long before).", 1, 10_000_000, read_only=True),
    _learner("exit_when_done", bool, True, "Stop the node when every source has done "
             "total_steps training steps and its final evaluation."),
    _learner("max_abs_value", float, 1e6, "Transitions with any |obs|, |action|, |reward| or "
             "|next_obs| above this are dropped (cause range): one absurd but finite row would "
             "poison the normalisers and every later loss (float32 overflow at 3.4e38).",
             1.0, 3.0e38),
)
# The learner mirrors its schedule into this one (and into ``horizon``), so it is declared
# by the learner itself rather than with LEARNER_PARAMS.
LEARNER_STAGE = _learner("stage", int, 1, "Current GT-Mb-Mf stage: 1 pre-training, "
                         "2 imitation, 3 fine-tuning. Set it (with horizon) to move the "
                         "schedule; given at start (params file, -p), 2 or 3 is where the "
                         "learner starts (1 leaves a resumed run at its checkpoint's).", 1, 3)

_rec = partial(_spec, "recorder", read_only=True)
RECORDER_PARAMS = (
    _rec("record_dir", str, "bags", "Folder holding the run folders."),
    _rec("run_id", str, "", "Run folder name; empty = run_<YYYYmmdd-HHMMSS>. A plain name "
         "(letters, digits, '.', '_', '-'; not starting with '.'): the run folder is always "
         "created inside record_dir (../x or /abs are refused)."),
    _rec("split", str, "episode", "Bag split: one bag per episode (the only mode).",
         choices=("episode",)),
    _rec("topics", tuple, DEFAULT_TOPICS, "Topics to record; relative names follow the node "
         "namespace. Add /rosout, or name:pkg/msg/Type for anything else."),
    _rec("stamp", str, "auto", "Log time: auto (sim time from /clock when it is published, "
         "else receive time) or receive.", choices=("auto", "receive")),
    _rec("close_grace_s", float, 0.5, "Seconds an episode bag stays open after its end (late "
         "messages).", 0.0, 60.0),
    _rec("route_delay_s", float, 1.0, "Longest a message waits for the observation that "
         "tells its episode.", 0.0, 60.0),
    _rec("flush_period_s", float, 1.0, "Seconds between MCAP chunk flush + fsync of open bags "
         "(the crash window).", 0.05, 3600.0),
    _rec("repeat_latched", bool, False, "Also write the latest transient_local message "
         "(actor_weights) at the start of every episode bag, so each bag replays on its own "
         "(off: the pendulum actor is ~0.5 MB, 3-4x the rest of a 200-step bag)."),
)


_evaluator = partial(_spec, "evaluator")
EVALUATOR_CONFIG = ("env_id", "seed", "eval_episodes", "out_dir", "resume", "overwrite",
                    "threads")
EVALUATOR_PARAMS = (
    _evaluator("eval_period_s", float, 10.0, "Evaluate the newest weights once this many "
               "seconds (wall clock) passed since the last snapshot (0: off).", 0.0, 86400.0,
               read_only=True),
    _evaluator("eval_every_versions", int, 0, "Also evaluate once this many new "
               "actor_weights versions arrived since the last snapshot (0: off).", 0,
               1_000_000_000, read_only=True),
    _evaluator("eval_every_steps", int, 0, "Also evaluate once the robot sent this many "
               "training transitions since the last snapshot's weights arrived (0: off); "
               "robot time, e.g. 100 = every 2 s at 50 Hz.", 0, 1_000_000_000,
               read_only=True),
    _evaluator("queue_size", int, 1, "Snapshots that may wait for evaluation; when full, the "
               "oldest is dropped and counted (skipped). 1: always the newest weights (a live "
               "monitor); more: every snapshot of the grid is evaluated, later if the CPU is "
               "busy (a benchmark).", 1, 100_000, read_only=True),
)


@dataclass(frozen=True)
class NodeSpec:
    """One node: the config fields it declares (None: all) and its node-only parameters."""

    name: str
    config: tuple[str, ...] | None
    params: tuple[ParamSpec, ...]
    state: tuple[ParamSpec, ...] = ()   # node-only, declared by the node itself (live state)

    def own(self) -> dict[str, ParamSpec]:
        """Node-only parameters by name (``params`` and ``state``)."""
        return {p.name: p for p in self.params + self.state}

    def reads(self, name: str) -> bool:
        """Whether the node declares config field ``name``."""
        return self.config is ALL_CONFIG or name in self.config


NODES: dict[str, NodeSpec] = {
    "learner": NodeSpec("learner", ALL_CONFIG, LEARNER_PARAMS, (LEARNER_STAGE,)),
    "policy": NodeSpec("policy", POLICY_CONFIG, POLICY_PARAMS),
    "sim": NodeSpec("sim", SIM_CONFIG, SIM_PARAMS),
    "recorder": NodeSpec("recorder", (), RECORDER_PARAMS),
    "evaluator": NodeSpec("evaluator", EVALUATOR_CONFIG, EVALUATOR_PARAMS),
}


def node_only_owners(name: str) -> list[str]:
    """The nodes that have ``name`` as a node-only parameter (usually one)."""
    return [n for n, spec in NODES.items() if name in spec.own()]


def node_param(node: str, name: str) -> ParamSpec:
    return NODES[node].own()[name]
