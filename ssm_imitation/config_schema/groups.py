"""The schema of every config group and the rules between groups: the one place to declare a key.

- a key of a group: one field in the group's class (type and range; the YAML file keeps the
  default and the comment);
- a new config group: its class and one entry in `GROUPS`;
- a new encoder: its argument class and one entry in `ENCODERS`, which is also the checkpoint
  loader's allow-list of the classes it builds;
- a rule between groups: a function decorated with `@rule(<groups it reads>)` yielding `Problem`s.

Every size (widths, layers, state sizes, steps, demos, trials, epochs, batch sizes, processes) and
every duration a run waits through has an upper bound (the MAX_* below): generous, far above any
shipped config, but finite, so that `model.hidden=1000000` or `collect.n_demos=1000000000` is a
one-line config error before anything is written, and a checkpoint naming such a size is refused
by the loader (it checks its model with the same schema).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from ssm_imitation.config_schema.base import (
    Axes,
    Dispatch,
    Fraction,
    Group,
    HalfRange,
    Index,
    Interval,
    Name,
    NonNegative,
    OpenUnit,
    Period,
    Positive,
    PositiveInterval,
    Problem,
    RuleError,
    Seconds,
    Size,
    UpTo,
    XY,
    default_choice,
    interval,
    rule,
    show,
    unique,
)
from ssm_imitation.keys import ACTION_SIGNALS, N_AXES, SIGNALS

STAGES = ("collect", "train", "evaluate_offline", "evaluate_online", "report")  # the app's stages, in order
CAMERAS = ("frontview", "agentview", "sideview", "birdview", "robot0_robotview", "robot0_eye_in_hand")

# Upper bounds (see the module docstring).
MAX_WIDTH = 4096  # units of a layer: d_model, hidden, dt_rank, obs_dim, act_dim
MAX_FF = 16384  # the Transformer's feed-forward width
MAX_STATE = 1024  # Mamba's d_state
MAX_LAYERS = 64  # n_blocks, num_layers, n_layers
MAX_HEADS = 256
MAX_KERNEL = 64  # Mamba's d_conv (steps)
MAX_EXPAND = 16
MAX_DURATION_S = 600.0  # s, an episode (task.max_duration)
MAX_STEPS = 300_000  # model steps: MAX_DURATION_S at the 2 ms simulation step (windows, horizons, contexts)
MAX_DEMOS = 10_000  # demonstrations of a set, of a batch
MAX_TRIALS = 10_000
MAX_EPOCHS = 1_000_000
MAX_PROCESSES = 256  # processes, threads, envs side by side
MAX_TRIES = 1_000  # attempts, retries, misses, cycles
MAX_WAIT_S = 60.0  # s, the waits of a demonstration (settling, pauses, pushes), a low-pass time constant
MAX_JOBS = 10_000  # runs of a study
MAX_FPS = 1_000
MAX_CHUNK = 1_000  # periods of a chunked prediction (objective.chunk)
MAX_ROLLOUT = 100  # sequence passes of the closed-loop loss (objective.rollout)
MAX_MEMBERS = 64  # encoders of a seed ensemble (train.members)
MAX_ENSEMBLE_EXPONENT = 50.0  # |objective.ensemble_decay| * (chunk - 1): the weights' range within exp(50)


class NoScene(Group):
    """The scene section of a task without objects: nothing varies."""


class ObjectScene(Group):
    """Per-trial scene variation of an object task (ssm_imitation/envs/scene.py); a missing key is nominal."""

    object_offset_m: HalfRange | None = None  # [x, y] half-range (m) of the object's placement
    target_offset_m: HalfRange | None = None  # [x, y] half-range (m) of the target's placement
    target_height_m: Interval | None = None  # [lo, hi] (m) pad under the target
    mass_scale: PositiveInterval | None = None  # [lo, hi] factor on the object's mass
    friction_scale: PositiveInterval | None = None  # [lo, hi] factor on its sliding friction


class CupScene(ObjectScene):
    target: Literal["square", "tray"] | None = None  # a flat marker (default) or a tray with a rim


class Scene(Group):
    """conf/scene/*.yaml: one section per task (each task takes its own as task.scene)."""

    name: Name
    up_down_repetitive: NoScene
    up_down_twice: NoScene
    cup_placing: CupScene
    case_loading: ObjectScene


class Task(Group):
    """conf/task/*.yaml: keys every task has."""

    name: Name
    env_name: Name
    control_period: Period  # s, model period of the demonstrations and of training
    max_duration: Seconds(MAX_DURATION_S)  # s, episode limit
    max_steps: Size(MAX_STEPS)  # episode limit in model steps (interpolated)
    scene: NoScene  # this task's section of the scene group
    trajectory_reference: bool  # closed loop: compare with the nearest test demonstration
    stop_after_cycles: Size(MAX_TRIES) | None  # closed loop: up-down cycles, then still; null = no check

    @model_validator(mode="after")
    def _period_fits(self):
        if self.control_period > self.max_duration:
            raise RuleError("control_period", self.control_period,
                            f"must be at most task.max_duration ({self.max_duration} s)")
        return self


class ObjectTask(Task):
    scene: ObjectScene
    object_pos: XY
    tilt_limit: Annotated[float, Field(gt=0, lt=1.5708)]  # rad
    release_angle: Positive  # rad, finger A opening counted as released


class CupPlacingTask(ObjectTask):
    scene: CupScene
    target_pos: XY


class CaseLoadingTask(ObjectTask):
    case_pos: XY


class Window(Group):
    name: Name
    length: Size(MAX_STEPS) | None  # model steps; null = whole episodes


class AInit(Group):
    """conf/a_init/*.yaml (and Mamba's `a_init` argument)."""

    name: Name
    learn: bool
    init: Literal["constant", "s4d_real", "geometric"]
    value: float | None  # 1/s in units of delta; constant and geometric need it < 0
    ratio: Positive | None = None  # geometric only

    @model_validator(mode="after")
    def _value_for_init(self):
        if self.init != "s4d_real" and (self.value is None or not self.value < 0):
            raise RuleError("value", self.value, f"must be a number < 0 for init={self.init!r}")
        return self


class Bilateral(Group):
    kp: Positive  # 1/s^2
    kd: Positive  # 1/s
    kf: Positive
    cutoff: Positive  # rad/s
    cutoff_velocity: Positive | None  # rad/s; null = cutoff
    cutoff_dob: Positive | None
    cutoff_rfob: Positive | None
    nominal_inertia: Literal["scheduled", "constant"]
    encoder_counts: Index  # per revolution; 0 = ideal angle
    torque_quantisation: bool
    torque_noise_std: NonNegative  # N*m
    no_load_speed: NonNegative  # rad/s; 0 = off
    seed: Index
    policy_reference: Literal["hold", "interpolate"]


class Data(Group):
    root: Name  # path of the demonstration cache


class Perturbation(Group):
    rate_hz: NonNegative  # pushes per second of free-space motion; 0 = off
    torque_nm: Axes  # N*m, peak push per axis
    duration_s: Seconds(MAX_WAIT_S)
    target: Literal["hand", "follower"] = "hand"  # the operator's hand (the leader) or the follower arm


class Variation(Group):
    time_cv: NonNegative  # coefficient of variation of the trial's timing factor
    segment_cv: NonNegative  # of each segment's duration
    profile_skew: Annotated[float, Field(ge=0, le=1)]  # +- warp of the speed profile (monotonic up to 1)
    path_bow_m: NonNegative
    path_scale: NonNegative
    pause_prob: Annotated[float, Field(ge=0, le=1)]
    pause_s: interval(Seconds(MAX_WAIT_S, zero=True))  # s
    perturbation: Perturbation


class Contact(Group):
    deviation_m: Positive
    dwell_s: Seconds(MAX_WAIT_S, zero=True)
    backoff_m: NonNegative
    backoff_s: Seconds(MAX_WAIT_S)
    max_retries: UpTo(MAX_TRIES)
    realign_noise_m: NonNegative


class Operator(Group):
    stiffness: Axes  # N*m/rad
    damping: Axes  # N*m*s/rad
    feedforward: NonNegative
    integral_time_s: Positive
    integral_max: Axes  # N*m
    max_torque: Axes  # N*m
    grip_moment: Interval  # N*m
    grip_close_deg: float
    ik_dt: Positive  # s
    variation: Variation
    contact: Contact


class Collect(Group):
    n_demos: Size(MAX_DEMOS)
    n_train: UpTo(MAX_DEMOS)
    obs_signals: Annotated[list[Literal[SIGNALS]], Field(min_length=1), AfterValidator(unique)]
    max_attempts: Size(MAX_TRIES)
    settle_s: Seconds(MAX_WAIT_S, zero=True)
    pictures: bool
    workers: Size(MAX_PROCESSES)  # processes collecting at once
    operator: Operator

    @model_validator(mode="after")
    def _split(self):
        if self.n_train > self.n_demos:
            raise RuleError("n_train", self.n_train, f"must be at most collect.n_demos ({self.n_demos})")
        return self


class Robust(Group):
    """Closed-loop robustness measures (train.robust), the same for every encoder."""

    input_noise_std: NonNegative  # normalised units, training passes only
    channel_dropout: Fraction  # chance an input channel is hidden for a training sequence
    self_feedback: Annotated[float, Field(ge=0, le=1)]  # share of steps whose arm-angle inputs are the model's own predictions
    output_margin: NonNegative | None  # share of each command's range; null = unbounded
    input_clip: Positive | None  # normalised units; null = off


class Train(Group):
    epochs: Size(MAX_EPOCHS)
    batch_size: Size(MAX_DEMOS)  # demos per batch
    lr: Positive
    weight_decay: NonNegative
    grad_clip: Positive | None  # max gradient norm; null = off
    horizon: Size(MAX_STEPS)  # model steps ahead
    val_fraction: OpenUnit
    checkpoint_every: Size(MAX_EPOCHS)  # epochs
    num_threads: Size(MAX_PROCESSES) | None  # null = torch's default
    seed: Index | None  # a training replicate's seed; null = the root seed
    members: Size(MAX_MEMBERS) = 1  # encoders of a seed ensemble (models/ensemble.py); 1 = one encoder
    pick: Literal["mean", "validation"] = "mean"  # how a seed ensemble executes: its mean, or its best member (evaluate/pick.py)
    pick_trials: Size(MAX_TRIALS) = 10  # validation trials per candidate with pick=validation
    pick_every: Size(MAX_EPOCHS) | None = None  # with pick=validation: each member's weights every this many epochs are candidates too
    pick_target: UpTo(MAX_TRIALS) | None = None  # with pick=validation: members trained one by one until a candidate has this many successes
    device: Literal["cpu", "cuda", "auto"] = "cpu"  # where training runs; auto = cuda when there is one
    robust: Robust


def host_port(v: str) -> str:
    """A UDP address "host:port" (evaluate.link_address)."""
    host, sep, port = v.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError("must be 'host:port' with a port 1-65535")
    return v


class Objective(Group):
    """conf/objective/*.yaml: what the encoder predicts and on which loop (train/objective.py)."""

    name: Name
    target: Literal["absolute", "motion", "motion_angles"]  # the leader's signals, or relative to the follower's
    chunk: Size(MAX_CHUNK)  # periods predicted at once (executed through temporal ensembling)
    ensemble_decay: float  # ensembling weight exp(-m i) of the i-th oldest prediction (m < 0: the newest count more)
    rollout: Size(MAX_ROLLOUT)  # periods of its own commands the loss sees through the closed loop; 1 = teacher forcing
    keyframe_weight: NonNegative = 0.0  # extra loss weight where the leader's motion changes; 0 = off
    refit_head: Literal["none", "all", "arm_angles"] = "none"  # the head's last layer refit after training (train/refit.py)


class Evaluate(Group):
    trials: Size(MAX_TRIALS)
    split: Literal["test", "validation"]  # trial seed stream
    first_trial: UpTo(MAX_TRIALS) = 0  # the split's first trial (its seed's index in the stream)
    control_period: Period | None  # s; null = the task's
    lpf_tau: Seconds(MAX_WAIT_S) | None  # s; null = off
    batch: Size(MAX_PROCESSES)
    hf_cutoff_hz: Positive
    stability_every: Size(MAX_STEPS) | None  # demo steps between the loop-gain probes; null = no probes
    video: bool
    video_camera: Literal[CAMERAS]
    link: Literal["inprocess", "udp"]  # where the policy runs: in this process, or behind the UDP link
    link_address: Annotated[str, AfterValidator(host_port)] | None  # "host:port" of a running server; null = serve in a thread
    link_key_file: Name | None  # the link's key file; null with a thread server = a fresh key in memory
    link_deadline: Annotated[float, Field(gt=0, le=1)]  # share of the control period a reply may take
    link_max_misses: Size(MAX_TRIES)  # consecutive late replies that stop a trial (failure kind link_lost)


class Run(Group):
    """The top-level keys that are not groups."""

    seed: Index
    stages: Annotated[list[Literal[STAGES]], Field(min_length=1), AfterValidator(unique)]
    figures: bool = True  # the run's PNG figures


# ---------------------------------------------------------------- encoders (also the checkpoint allow-list)


class EncoderArgs(Group):
    obs_dim: Size(MAX_WIDTH)
    act_dim: Size(MAX_WIDTH)
    chunk: Size(MAX_CHUNK) = 1  # periods predicted per step (objective.chunk)
    ensemble_decay: float = 0.0  # temporal ensembling weight of the executed command (objective.ensemble_decay)


class MambaArgs(EncoderArgs):
    d_model: Size(MAX_WIDTH)
    n_blocks: Size(MAX_LAYERS)
    d_state: Size(MAX_STATE)
    d_conv: Size(MAX_KERNEL)
    expand: Size(MAX_EXPAND)
    gmlp: bool
    dropout: Fraction
    dt_rank: Size(MAX_WIDTH) | Literal["auto"]
    a_init: AInit | None
    scan: Literal["auto", "numba", "torch"] = "auto"  # sequence-mode scan; auto = numba on the CPU, torch elsewhere
    skips: bool = True  # the blocks' residual and D skip; +model.skips=false is a diagnostic without them
    norm: bool = False  # Mamba's RMSNorm before each block and before the head


class LSTMArgs(EncoderArgs):
    hidden: Size(MAX_WIDTH)
    num_layers: Size(MAX_LAYERS)
    dropout: Fraction


class ReplayArgs(EncoderArgs):
    mode: Literal["demo", "mean"]  # one training demonstration, or their time-normalised mean
    max_len: Size(MAX_STEPS)  # trajectory capacity (steps)


class TransformerArgs(EncoderArgs):
    d_model: Size(MAX_WIDTH)
    n_heads: Size(MAX_HEADS)
    n_layers: Size(MAX_LAYERS)
    d_ff: Size(MAX_FF)
    dropout: Fraction
    context: Size(MAX_STEPS) | None  # steps; null = the episode (max_len)
    max_len: Size(MAX_STEPS) | None

    @model_validator(mode="after")
    def _shapes(self):
        if self.d_model % self.n_heads:
            raise RuleError("n_heads", self.n_heads, f"must divide model.d_model ({self.d_model})")
        if self.context is None and self.max_len is None:
            raise RuleError("max_len", self.max_len, "must be an integer >= 1 when model.context is null")
        return self


# `_target_` -> its arguments. The only classes a config or a checkpoint may build.
ENCODERS: dict[str, type[EncoderArgs]] = {
    "ssm_imitation.models.Mamba": MambaArgs,
    "ssm_imitation.models.LSTM": LSTMArgs,
    "ssm_imitation.models.Transformer": TransformerArgs,
    "ssm_imitation.models.Replay": ReplayArgs,
}


class CSVLoggerArgs(Group):
    """conf/logger/csv.yaml: TorchRL's CSVLogger (ssm_imitation/report/loggers.py)."""

    log_dir: Name | None = None  # folder; null = <run>/logs
    video_format: Literal["pt", "memmap", "mp4"] = "pt"
    video_fps: Size(MAX_FPS) = 10


class TensorboardLoggerArgs(Group):
    """conf/logger/tensorboard.yaml: TorchRL's TensorboardLogger."""

    log_dir: Name | None = None  # folder; null = <run>/logs


class WandbLoggerArgs(Group):
    """conf/logger/wandb.yaml: TorchRL's WandbLogger."""

    save_dir: Name | None = None  # folder; null = <run>/logs
    project: Name = "ssm_imitation"
    offline: bool = False
    video_fps: Size(MAX_FPS) = 10


class MLFlowLoggerArgs(Group):
    """conf/logger/mlflow.yaml: TorchRL's MLFlowLogger."""

    tracking_uri: Name | None = None  # null = a file store in <run>/logs/mlruns
    video_fps: Size(MAX_FPS) = 10


# `_target_` -> its arguments: the TorchRL loggers the `logger` group may build.
LOGGERS: dict[str, type[Group]] = {
    "torchrl.record.loggers.CSVLogger": CSVLoggerArgs,
    "torchrl.record.loggers.TensorboardLogger": TensorboardLoggerArgs,
    "torchrl.record.loggers.WandbLogger": WandbLoggerArgs,
    "torchrl.record.loggers.MLFlowLogger": MLFlowLoggerArgs,
}

TASKS = {"UpDownRepetitive": Task, "UpDownTwice": Task, "CupPlacing": CupPlacingTask, "CaseLoading": CaseLoadingTask}

# Config group -> its schema.
class StudyBlock(Group):
    base: list[str] = []  # Hydra overrides of every run of the block
    sweep: dict[str, list] = {}  # key -> values: every combination is a run
    probe: dict[str, list] = {}  # swept key -> values: only the runs with them probe the loop gains; {} = every run


class Study(Group):
    """A study's job list (ssm_imitation/study.py)."""

    name: Name  # its sweep folder's name
    job: Index | None  # the job this Hydra job runs; null: none (set by the sweep)
    only: list[Name] | None  # the blocks to run; null = all
    jobs: Size(MAX_JOBS)  # how many jobs the sweeper runs (study.job=range(0, jobs)), = the blocks' runs
    blocks: Annotated[dict[str, StudyBlock], Field(min_length=1)]


class SweepScale(Group):
    """What a study's size depends on (conf/scale/*.yaml)."""

    seeds: Annotated[list[Index], Field(min_length=1), AfterValidator(unique)]  # training seeds
    scenes: Annotated[list[Literal["varied", "fixed"]], Field(min_length=1), AfterValidator(unique)] = ["varied"]  # Table II's
    tasks: Annotated[list[Literal["cup_placing", "case_loading"]], Field(min_length=1), AfterValidator(unique)] = [
        "cup_placing", "case_loading"]  # the object tasks of the paper study
    updown_tasks: Annotated[list[Literal["up_down_repetitive", "up_down_twice"]], Field(min_length=1),
                            AfterValidator(unique)] = ["up_down_repetitive", "up_down_twice"]  # its Table I's
    gmlp_n_train: Size(MAX_DEMOS)  # training demos of the gated-MLP analysis


GROUPS: dict[str, type[Group] | Dispatch] = {
    "task": Dispatch("env_name", TASKS),
    "scene": Scene,
    "window": Window,
    "a_init": AInit,
    "bilateral": Bilateral,
    "data": Data,
    "collect": Collect,
    "train": Train,
    "objective": Objective,
    "evaluate": Evaluate,
    "model": Dispatch("_target_", ENCODERS, consumed=True),
    "study": Study,
    "sweep_scale": SweepScale,
    "logger": Dispatch("_target_", LOGGERS, consumed=True),
}


# ---------------------------------------------------------------- rules between groups


@rule("study")
def _study_jobs(c: dict, choices: dict):
    from ssm_imitation.study import study_jobs

    n = len(study_jobs(c["study"]))
    if c["study"]["jobs"] != n:
        yield Problem("study.jobs", c["study"]["jobs"], f"must be {n}, the number of runs of study.blocks")
    if c["study"]["job"] is not None and c["study"]["job"] >= n:
        yield Problem("study.job", c["study"]["job"], f"must be < {n} (the study's runs)")


@rule("train")
def _device_present(c: dict, choices: dict):
    if c["train"]["device"] == "cuda":
        import torch

        if not torch.cuda.is_available():
            yield Problem("train.device", "cuda", "no CUDA device here (torch.cuda.is_available() is False); "
                          "use train.device=cpu or auto")


@rule("model", "collect")
def _observation_width(c: dict, choices: dict):
    want = N_AXES * len(c["collect"]["obs_signals"])
    if c["model"]["obs_dim"] != want:
        yield Problem("model.obs_dim", c["model"]["obs_dim"],
                      f"must be {want} ({N_AXES} axes x collect.obs_signals {show(c['collect']['obs_signals'])})")


@rule("model")
def _action_width(c: dict, choices: dict):
    want = N_AXES * len(ACTION_SIGNALS)
    if c["model"]["act_dim"] != want:
        yield Problem("model.act_dim", c["model"]["act_dim"],
                      f"must be {want} (the leader's {' and '.join(ACTION_SIGNALS)} of {N_AXES} axes)")


@rule("model", "a_init")
def _a_init_needs_mamba(c: dict, choices: dict):
    chosen = choices.get("a_init")
    if "a_init" not in ENCODERS[c["model"]["_target_"]].model_fields and chosen not in (None, default_choice("a_init")):
        yield Problem("a_init", chosen, f"sets Mamba's A matrix, but model {choices.get('model', c['model']['_target_'])} "
                                        "has none; drop the a_init override or use +model=mamba")


@rule("model", "objective")
def _objective_needs_a_trained_encoder(c: dict, choices: dict):
    if c["model"]["_target_"] == "ssm_imitation.models.Replay":
        o = c["objective"]
        for key, plain in (("target", "absolute"), ("chunk", 1), ("rollout", 1), ("keyframe_weight", 0.0),
                           ("refit_head", "none")):
            if o.get(key, plain) != plain:
                yield Problem(f"objective.{key}", o.get(key), f"must be {plain} for a blind replay (it learns nothing); "
                                                          "use objective=absolute")


@rule("objective")
def _ensemble_weights_finite(c: dict, choices: dict):
    o = c["objective"]
    if not abs(o["ensemble_decay"]) * (o["chunk"] - 1) <= MAX_ENSEMBLE_EXPONENT:
        yield Problem("objective.ensemble_decay", o["ensemble_decay"],
                      f"|ensemble_decay| * (objective.chunk - 1) must be at most {MAX_ENSEMBLE_EXPONENT:g} (finite weights)")


@rule("model", "collect", "objective")
def _motion_needs_the_angles(c: dict, choices: dict):
    if c["objective"]["target"] != "absolute" and "pos" not in c["collect"]["obs_signals"]:
        yield Problem("objective.target", c["objective"]["target"], "needs the follower angles in collect.obs_signals (pos)")


@rule("window", "task")
def _window_fits_episode(c: dict, choices: dict):
    n, limit = c["window"]["length"], c["task"]["max_steps"]
    if n is not None and n > limit:
        yield Problem("window.length", n, f"must be at most the episode limit task.max_steps ({limit} steps)")


@rule("train", "task")
def _horizon_fits_episode(c: dict, choices: dict):
    if c["train"]["horizon"] >= c["task"]["max_steps"]:
        yield Problem("train.horizon", c["train"]["horizon"],
                      f"must be less than the episode limit task.max_steps ({c['task']['max_steps']} steps)")


@rule("run", "collect")
def _demos_for_the_stages(c: dict, choices: dict):
    n, n_train = c["collect"]["n_demos"], c["collect"]["n_train"]
    if "train" in c["stages"] and n_train < 2:
        yield Problem("collect.n_train", n_train, "must be at least 2 to train (one demo is held out for validation)")
    if "evaluate_offline" in c["stages"] and n - n_train < 1:
        yield Problem("collect.n_train", n_train, f"must be less than collect.n_demos ({n}) to leave a test demo "
                                                   "for evaluate_offline")


@rule("train")
def _pick_needs_candidates(c: dict, choices: dict):
    t = c["train"]
    if t["pick"] == "validation" and t["members"] < 2 and t["pick_every"] is None:
        yield Problem("train.pick", "validation", "must be mean unless train.members >= 2 or train.pick_every is set "
                                                  "(validation picks one of several candidates)")
    if t["pick_every"] is not None:
        if t["pick"] != "validation":
            yield Problem("train.pick_every", t["pick_every"], "must be null unless train.pick=validation")
        elif t["pick_every"] > t["epochs"]:
            yield Problem("train.pick_every", t["pick_every"], f"must be at most train.epochs ({t['epochs']})")
    if t["pick_target"] is not None:
        if t["pick"] != "validation":
            yield Problem("train.pick_target", t["pick_target"], "must be null unless train.pick=validation")
        elif t["pick_target"] > t["pick_trials"]:
            yield Problem("train.pick_target", t["pick_target"], f"must be at most train.pick_trials ({t['pick_trials']})")


@rule("train", "evaluate")
def _pick_judged_on_fresh_trials(c: dict, choices: dict):
    t, ev = c["train"], c["evaluate"]
    if t["pick"] == "validation" and ev["split"] == "validation" and ev["first_trial"] < t["pick_trials"]:
        yield Problem("evaluate.first_trial", ev["first_trial"],
                      f"must be at least train.pick_trials ({t['pick_trials']}) with train.pick=validation and "
                      "evaluate.split=validation: the pick's own validation trials would judge it")


@rule("evaluate")
def _link_options(c: dict, choices: dict):
    ev = c["evaluate"]
    if ev["link"] == "udp":
        if ev["batch"] != 1:
            yield Problem("evaluate.batch", ev["batch"], "must be 1 with evaluate.link=udp (one session at a time)")
        if ev["link_address"] is not None and ev["link_key_file"] is None:
            yield Problem("evaluate.link_address", ev["link_address"],
                          "must come with evaluate.link_key_file (the server's key file)")
    else:
        for k in ("link_address", "link_key_file"):
            if ev[k] is not None:
                yield Problem(f"evaluate.{k}", ev[k], "must be null unless evaluate.link=udp")


@rule("evaluate", "task")
def _evaluation_timing(c: dict, choices: dict):
    ev, task = c["evaluate"], c["task"]
    if ev["control_period"] is not None and ev["control_period"] > task["max_duration"]:
        yield Problem("evaluate.control_period", ev["control_period"],
                      f"must be at most task.max_duration ({task['max_duration']} s)")
    nyquist = 0.5 / task["control_period"]
    if ev["hf_cutoff_hz"] >= nyquist:
        yield Problem("evaluate.hf_cutoff_hz", ev["hf_cutoff_hz"],
                      f"must be below the Nyquist frequency of task.control_period ({nyquist:g} Hz)")
