"""Typed configuration, one dataclass per concern.

Every field carries its documentation and its valid range in ``metadata`` (``knob``); the
same text and ranges become the ROS parameter descriptors (``gtmbmf_ros.nodes.params``) and the
README table, so there is exactly one place where a knob is described: adding a field is one
``knob`` line here.  The defaults follow the paper; ``config/<task>.yaml`` holds only what a task
changes.  Field names are unique across all sections (and with the node-only parameters of
``core.node_params``) so a flat ROS parameter name (``horizon``) maps to exactly one field.
"""
from __future__ import annotations

import dataclasses
import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from .node_params import node_only_owners
from .spec import ConfigError, ParamSpec


def knob(default: Any, doc: str, lo: float | None = None, hi: float | None = None,
         choices: tuple | None = None, read_only: bool = False, step: float | None = None,
         check: Callable[[Any], str | None] | None = None) -> Any:
    """A dataclass field with its documentation, range and live-change safety.

    ``check`` validates what a range or a list of choices cannot say (a format); it returns
    why a value is refused, or None."""
    meta = {"doc": doc, "range": (lo, hi), "choices": choices, "read_only": read_only,
            "step": step, "check": check}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta)


ALGOS = ("gtmbmf", "ddpg", "mbmf", "mpc", "mve")
LEARNERS = ("ddpg", "sac")
PLAN_SAMPLING = ("uniform", "policy", "mixed")
PLAN_PRECISION = ("exact", "fast", "bf16")
SCHEDULE_CLOCKS = ("env_steps", "updates")
PLANNERS = ("random", "cem", "mppi")
DEVICE_FORMS = "auto, cpu, cuda or cuda:N"


def device_problem(value: str) -> str | None:
    """Why ``value`` is not a device name this package accepts (whether the machine has that
    device is checked where it is used, by the learner: a policy node may run elsewhere)."""
    if re.fullmatch(r"auto|cpu|cuda(:\d+)?", value):
        return None
    return f"device: {value!r} is not {DEVICE_FORMS}"


@dataclass
class ModelConfig:
    """Network shapes. Fixed once the networks exist, so read-only at runtime."""

    actor_hidden: list = knob([256, 256], "Actor mu hidden layer widths.", read_only=True)
    critic_hidden: list = knob([256, 256], "Critic Q hidden layer widths.", read_only=True)
    critic_layer_norm: bool = knob(False, "Beyond the paper: LayerNorm on each of the critic's "
                                   "hidden layers, before the ReLU (as TD-MPC2's and RLPD's "
                                   "critics), which bounds the features Q is read from.",
                                   read_only=True)
    model_hidden: list = knob([128], "Dynamics/reward/termination hidden widths "
                              "(paper: one layer of 128).", read_only=True)
    termination_head: bool = knob(False, "Learn P(terminated | s, a); the planner and MVE stop "
                                  "adding reward after a predicted termination (beyond the "
                                  "paper; for early-terminating tasks such as Hopper).",
                                  read_only=True)


@dataclass
class LearnConfig:
    """Gradient-update settings (all stages)."""

    gamma: float = knob(0.99, "Discount factor gamma.", 0.0, 1.0, read_only=True)
    tau: float = knob(0.005, "Soft target update rate for Q' and mu'.", 0.0, 1.0)
    actor_lr: float = knob(1e-4, "Actor learning rate (paper: 1e-4).", 1e-7, 1.0)
    critic_lr: float = knob(1e-3, "Critic learning rate (paper: 1e-3).", 1e-7, 1.0)
    model_lr: float = knob(1e-3, "Dynamics/reward model learning rate (paper: 1e-3).", 1e-7, 1.0)
    batch_size: int = knob(256, "Minibatch size for every update.", 1, 65536)
    buffer_size: int = knob(1_000_000, "Replay buffer capacity (transitions).", 1, 100_000_000,
                            read_only=True)
    learning_starts: int = knob(256, "Env steps collected before the first update.", 1, 10_000_000)
    random_steps: int = knob(1000, "Stage 1 starts with this many uniformly random actions.",
                             0, 10_000_000)
    updates_per_step: int = knob(1, "Actor/critic gradient updates per env step (UTD).", 0, 64)
    model_updates_per_step: int = knob(1, "Dynamics/reward updates per env step.", 0, 64)
    exploration_noise: float = knob(0.1, "Gaussian action noise std, as a fraction of the "
                                    "half action range.", 0.0, 10.0)
    learner: str = knob("ddpg", "The model-free actor-critic under every algo. ddpg: the "
                        "paper's deterministic mu and Q (TD3 is ddpg with twin_critic, "
                        "target_noise 0.2 and policy_delay 2). sac (beyond the paper; SB3's "
                        "SAC): a squashed Gaussian actor, twin soft Q (twin_critic implied), "
                        "no target actor, entropy coefficient alpha tuned from 1 towards the "
                        "target entropy -dim(A) at actor_lr; it explores by sampling pi "
                        "(exploration_noise only noises algo mpc's planner actions; target_noise "
                        "unused) and evaluates with the mean action. Stage 2: the mean action imitates the planner's labels by "
                        "MSE (a likelihood would fit the std to the planner's sampling "
                        "spread) and alpha is held (tuned under blend_horizon once SAC's loss "
                        "is in the blend); the critic learns by the soft TD target; "
                        "the planner's terminal value is min Q'(s_H, a) - alpha log pi(a|s_H) "
                        "at the mean action a (deterministic, so sampling noise cannot win "
                        "the argmax). Not with algo mve.", choices=LEARNERS, read_only=True)
    twin_critic: bool = knob(False, "Beyond the paper (TD3's clipped double Q): a second "
                             "critic head; TD targets and the planner's terminal value use the "
                             "smaller of the two, against Q over-estimation.", read_only=True)
    target_noise: float = knob(0.0, "Beyond the paper (TD3's target policy smoothing): "
                               "Gaussian noise std on mu'(s') in the TD target, as a fraction "
                               "of the half action range, clipped at 2.5 std (0: DDPG; TD3: "
                               "0.2).", 0.0, 10.0)
    policy_delay: int = knob(1, "Actor (DPG or imitation) and target updates once every this "
                             "many critic updates (1: DDPG; TD3: 2).", 1, 64)
    mve_horizon: int = knob(2, "MVE: imagined steps in the critic target (paper: 2 worked).",
                            1, 50)


@dataclass
class PlannerConfig:
    """The MPC planner (stage 2 labels, pure-MPC control): random shooting, CEM or MPPI."""

    planner: str = knob("random", "random: the paper's random shooting (K sequences, the best "
                        "first action); cem / mppi (beyond the paper, after TD-MPC2): "
                        "plan_iterations rounds sharing the same K model rollouts, each refitting "
                        "a Gaussian over action sequences to its elites (cem: their plain mean; "
                        "mppi: weighted by score, plan_temperature), the first round drawn as "
                        "random shooting draws, the label the best sequence scored in any round.",
                        choices=PLANNERS)
    num_samples: int = knob(20, "K: action sequences sampled per start state (paper: 20).",
                            1, 100_000)
    terminal_value: bool = knob(True, "Add gamma^H Q'(s_H, mu'(s_H)) to each score (off: the "
                                "paper's original Mb-Mf planner).")
    include_policy: bool = knob(False, "Beyond the paper: one of the K sequences is the target "
                                "actor's own rollout, so a label is never worse than mu' "
                                "under the model.")
    plan_sampling: str = knob("uniform", "uniform: the paper's random shooting in the action "
                              "box; policy (beyond the paper): K Gaussian perturbations of "
                              "the online actor's model rollout, the unperturbed one included; "
                              "mixed: half of K such perturbations, half uniform.",
                              choices=PLAN_SAMPLING)
    plan_noise: float = knob(0.3, "plan_sampling=policy/mixed: perturbation std as a "
                             "fraction of the half action range.", 0.0, 10.0)
    plan_iterations: int = knob(4, "cem/mppi: rounds per planner call (at most K). Each round "
                                "scores K // plan_iterations sequences (the first also the "
                                "remainder): every planner scores exactly K per start state.",
                                1, 64)
    plan_elite_frac: float = knob(0.125, "cem/mppi: the best fraction of a round's sequences "
                                  "that the next round's Gaussian is fitted to (at least one; "
                                  "TD-MPC2: 64 of 512).", 0.001, 1.0)
    plan_temperature: float = knob(0.5, "mppi: elite weights exp((score - best) / (T x the "
                                   "elite scores' std)): in units of the elites' spread, so "
                                   "one T fits any reward scale; small T: the best elite, "
                                   "large T: the plain CEM mean.", 0.001, 1000.0)
    plan_std: float = knob(0.5, "cem/mppi: the Gaussian's std at a warm start and the upper "
                           "bound of every refitted std, as a fraction of the half action "
                           "range.", 0.001, 10.0)
    plan_min_std: float = knob(0.05, "cem/mppi: lower bound of a refitted std (fraction of the "
                               "half action range; plan_std wins if smaller), so a round "
                               "never collapses onto one sequence.", 0.0, 10.0)
    plan_warm_start: bool = knob(True, "cem/mppi acting (algo mpc): draw half of each env "
                                 "step's first round around the previous step's final mean, "
                                 "shifted by one step (the last action repeated), the other "
                                 "half as a cold start does (mu's proposals stay), as TD-MPC2 "
                                 "does; reset at every "
                                 "episode start. Imitation labels on replay states never "
                                 "warm-start (no previous plan exists for a sampled state).")
    plan_batch: int = knob(0, "Start states labelled per imitation update (0: the whole "
                           "minibatch).", 0, 65536)
    plan_every: int = knob(1, "Imitation: one planner call labels this many consecutive "
                           "actor updates of an env step, which all fit the same plan_batch "
                           "states and labels (1: fresh labels for every update, as in the "
                           "paper; updates_per_step: one planner call per env step).", 1, 64)
    label_memory: int = knob(1, "Imitation: each actor update fits the states and labels of "
                             "the last this many planner calls together, the newest included "
                             "(1: only the newest). With plan_every > 1 the updates between "
                             "two calls then see more distinct labels for the same planner "
                             "cost; calls older than the current env step are at most "
                             "label_memory - 1 calls old.", 1, 64)
    plan_overlap: bool = knob(False, "Imitation: each planner call runs on a second thread "
                              "while the training thread goes on, and its labels are fitted "
                              "at the next call's place (one call late; a stage's first call "
                              "plans in place), so the update does not wait for the planner "
                              "when a core (or a GPU) is free. Reproducible: a run depends on "
                              "its seed, not on thread timing, and resumes exactly (it is "
                              "not the run without plan_overlap). Not with plan_async (the "
                              "learner node's free-running planner thread).",
                              read_only=True)
    plan_precision: str = knob("exact", "exact: the planner's reference float32 arithmetic, "
                               "reproducible to the bit; fast: the same scores up to float "
                               "rounding from a model rollout with the normalisers folded "
                               "into the weights (the rollout about 2.5x cheaper, the terminal "
                               "value unchanged; labels can differ only between sequences "
                               "whose scores tie to ~1e-6); bf16: fast with the terminal "
                               "value's hidden-to-hidden layers in bfloat16 (Q' off by ~1e-3 "
                               "relative, which moves 30-45 % of the labels of a trained "
                               "agent to near-best sequences; the value about 1.6x cheaper "
                               "where bfloat16 matmuls are native: AMX / AVX512-BF16 CPUs, "
                               "GPUs; slower elsewhere).",
                               choices=PLAN_PRECISION)
    plan_rescore: int = knob(0, "plan_precision bf16: the best this many sequences of each "
                             "start state by their bf16 score are scored again with the "
                             "float32 terminal value (fast's), so the label is picked by "
                             "float32 scores among them; the other sequences keep their bf16 "
                             "score (0: off, bf16 scores alone). A few per state cost a few "
                             "K-ths of the value and give back nearly every label of fast "
                             "(docs/results.md, 'Session 22'). Used only with bf16.",
                             0, 100_000)


@dataclass
class ScheduleConfig:
    """The three-stage GT-Mb-Mf schedule and the baselines that share its code."""

    algo: str = knob("gtmbmf", "gtmbmf | ddpg (H = 0 throughout) | mbmf (fixed H for "
                     "imitation_episodes, then a hard switch) | mpc (act with the planner) | "
                     "mve (DDPG with model-based value expansion).", choices=ALGOS,
                     read_only=True)
    pretrain_episodes: int = knob(5, "E_p: model-free pre-training episodes (stage 1).",
                                  0, 1_000_000)
    horizon: int = knob(5, "H: planning horizon; at runtime, the current horizon. In stage 2, "
                        "0 ends imitation (stage 3).", 0, 50)
    reduce_every: int = knob(2, "E_rd: stage-2 episodes between horizon reductions by 1.",
                             1, 1_000_000)
    min_horizon: int = knob(1, "Beyond the paper: the last horizon the schedule imitates at; "
                            "when a reduction would take H below it, imitation ends (stage 3) "
                            "instead. 1: the paper (H runs down to 1). The pendulum's labels "
                            "are worst at H 1-2, but ending at 3 did not make its runs hold "
                            "-200 more often (docs/results.md, 'A stable imitation stage').",
                            1, 50)
    blend_horizon: int = knob(0, "Beyond the paper: in stage 2 the actor's loss moves from "
                              "imitating the planner to the learner's own actor loss as H "
                              "falls: w x the MSE to the labels (in half action ranges) + "
                              "(1 - w) x 2.5 x DDPG's -Q(s, mu(s)) (learner sac: SAC's policy "
                              "loss, alpha tuned while that term is in) over the batch's "
                              "mean |Q| (TD3+BC's form), w = min(1, H / blend_horizon); stage "
                              "3 keeps that loss at w = 0, so its scale does not jump at the "
                              "switch. 0: imitation alone down to H 1, then DDPG (the paper). "
                              "10 on the pendulum's cheap labels (plan_every 4, label_memory "
                              "4): -200 held to the end on 18 of 20 seeds instead of 13 "
                              "(docs/results.md, 'Session 12').",
                              0, 50)
    q_filter: bool = knob(False, "Beyond the paper (Nair et al. 2018's Q-filter): in stage 2 "
                          "the actor imitates a label only where the critic rates it above the "
                          "actor's own action, Q(s, label) > Q(s, mu(s)); the other rows drop "
                          "out of the imitation term (it shrinks as labels lose to the actor). "
                          "With blend_horizon the model-free term is unchanged.")
    imitation_episodes: int = knob(10, "E_mb: length of the imitation stage for algo=mbmf.",
                                   1, 1_000_000)
    pretrain_steps: int = knob(0, "E_p counted in env steps (0: count pretrain_episodes). "
                               "Stage 1 ends at the first episode end at or after this many "
                               "env steps; for early-terminating tasks, whose first episodes "
                               "are a few steps long.", 0, 10**10)
    reduce_every_steps: int = knob(0, "E_rd counted in env steps (0: count reduce_every): H "
                                   "drops by 1 at the first episode end this many env steps "
                                   "after it last changed.", 0, 10**10)
    imitation_steps: int = knob(0, "E_mb counted in env steps (0: count imitation_episodes).",
                                0, 10**10)
    schedule_clock: str = knob("env_steps", "What pretrain_steps, reduce_every_steps and "
                               "imitation_steps count: env_steps (training transitions) or "
                               "updates (transitions the learner has trained on: the same in "
                               "lockstep; with a decoupled learner that falls behind a "
                               "real-time robot, every stage still gets the updates it gets in "
                               "lockstep, where counting transitions would run the imitation "
                               "stage out with few updates).", choices=SCHEDULE_CLOCKS,
                               read_only=True)


@dataclass
class TrainerConfig:
    """In-process trainer and learner bookkeeping."""

    env_id: str = knob("gtmbmf/MujocoPendulum-v0", "Gymnasium id of the task.", read_only=True)
    seed: int = knob(0, "Seed for env, torch, numpy.", 0, 2**31 - 1, read_only=True)
    total_steps: int = knob(20_000, "Env steps to train for.", 1, 10**10)
    eval_every: int = knob(1, "Evaluate every this many training episodes (0: never).",
                           0, 1_000_000)
    eval_episodes: int = knob(10, "Deterministic episodes per evaluation.", 1, 1000)
    out_dir: str = knob("runs/pendulum", "Run directory: CSVs, plot, checkpoints.",
                        read_only=True)
    checkpoint_every: int = knob(10, "Write a checkpoint every this many episodes (0: never).",
                                 0, 1_000_000)
    resume: bool = knob(False, "Continue the run in out_dir from its checkpoint.pt (refused "
                        "if there is none).", read_only=True)
    overwrite: bool = knob(False, "Start a new run in an out_dir that holds a previous one, "
                           "replacing its CSVs and checkpoint (without it, or resume, such a "
                           "start is refused).", read_only=True)
    threads: int = knob(1, "torch intra-op threads (small MLPs run fastest on 1).", 1, 64,
                        read_only=True)
    device: str = knob("auto", "Where the learner's networks, optimisers, minibatches and "
                       "planner live: auto (CUDA if this machine has it, else the CPU), cpu, "
                       "cuda or cuda:N. cuda on a machine without CUDA is refused at start.",
                       read_only=True, check=device_problem)


SECTIONS = {"model": ModelConfig, "learn": LearnConfig, "planner": PlannerConfig,
            "schedule": ScheduleConfig, "trainer": TrainerConfig}


@dataclass
class Config:
    """All sections together; YAML files mirror this nesting."""

    model: ModelConfig = field(default_factory=ModelConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)

    def flat(self) -> dict[str, Any]:
        """Flat {field: value} over all sections (names are unique)."""
        return {spec.name: getattr(getattr(self, spec.section), spec.name)
                for spec in field_specs()}

    def set_flat(self, name: str, value: Any) -> None:
        """Set one field by its flat name, after validation."""
        spec = spec_by_name().get(name)
        if spec is None:
            raise ConfigError(unknown_field(name))
        reason = spec.check(value)
        if reason:
            raise ConfigError(reason)
        setattr(getattr(self, spec.section), name, spec.coerce(value))


def _annotation_type(f: dataclasses.Field) -> type:
    return {"list": list, "bool": bool, "int": int, "float": float, "str": str}[str(f.type)]


def field_specs() -> list[ParamSpec]:
    """Every field of every section, in declaration order."""
    specs = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            lo, hi = f.metadata["range"]
            specs.append(ParamSpec(section, f.name, _annotation_type(f), default,
                                   f.metadata["doc"], lo, hi, f.metadata["choices"],
                                   f.metadata["read_only"], f.metadata["check"]))
    return specs


def spec_by_name() -> dict[str, ParamSpec]:
    return {s.name: s for s in field_specs()}


def iter_specs(section: str) -> Iterator[ParamSpec]:
    return (s for s in field_specs() if s.section == section)


ROS_SHARED = "/**"   # the params-file block every node reads


def unknown_field(name: str) -> str:
    """``unknown field horizn (did you mean horizon?)``; names a node-only parameter's node."""
    owners = node_only_owners(name)
    if owners:
        return (f"{name}: a node-only parameter of the {' and '.join(owners)} node, not a "
                "config field (set it in the params file or with the launcher's --set)")
    close = difflib.get_close_matches(name, list(spec_by_name()), n=1)
    return f"unknown field {name}" + (f" (did you mean {close[0]}?)" if close else "")


def from_dict(data: dict[str, Any] | None) -> Config:
    """Build a validated Config from nested {section: {field: value}}; unknown keys are errors."""
    cfg = Config()
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of sections, got {type(data).__name__}")
    for section, values in data.items():
        if section not in SECTIONS:
            raise ConfigError(f"unknown config section {section!r} (known: "
                              f"{', '.join(SECTIONS)})")
        names = {s.name for s in iter_specs(section)}
        for name, value in (values or {}).items():
            if name not in names:
                raise ConfigError(f"unknown field {section}.{name}")
            cfg.set_flat(name, value)
    return cfg


def from_ros_params(data: dict[str, Any]) -> Config:
    """A Config from a ROS 2 params file's ``/**: ros__parameters:`` block, the whole file
    validated (node blocks and node-only settings included; see ``core.params_file``)."""
    from .params_file import parse_params   # params_file builds on this module

    return parse_params(data).config


def load_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> Config:
    """Read a config file (``None``: defaults) and apply flat ``name=value`` overrides.

    Accepts the ROS params-file form (what config/*.yaml hold) and the nested
    ``{section: {field: value}}`` form. Raises ConfigError (one line, naming the file and
    the key) on anything it cannot use.
    """
    from .params_file import is_ros_params, read_yaml

    cfg = Config()
    if path:
        data = read_yaml(path)
        try:
            cfg = from_ros_params(data) if is_ros_params(data) else from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    for name, value in (overrides or {}).items():
        if name not in spec_by_name():
            raise ConfigError(unknown_field(name))
        cfg.set_flat(name, value)
    return cfg


def to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    return dataclasses.asdict(cfg)
