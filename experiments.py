"""experiments.py: the paper's tables and figures, each rerun by one command.

    python experiments.py table1  [--scale tiny|small|paper] [--seeds 1] [--out results/]
    python experiments.py table2  ...      # the ladder from Kipf's decoder to SwarmNet, Boids
    python experiments.py chaser  ...      # the chaser's SwarmNet given its chase graph, or every pair
    python experiments.py helbing ...      # SwarmNet on Helbing with one change to its training at a time
    python experiments.py samples ...      # error against the number of training demonstrations
    python experiments.py sizes   ...      # one model on 3 to 40 agents, before and after fine-tuning
    python experiments.py figures ...      # Figs. 6, 8 and 10: predicted paths, from the others' checkpoints
    python experiments.py table1 --jobs 2  # two trainings at a time, one core each
    python experiments.py list             # what each experiment runs at each scale

An experiment is a list of steps, each a file in OUT/work/ named after what made it (the data, a
checkpoint per model and training seed, its evaluation), so a stopped run goes on where it was
and more seeds add only the missing trainings. OUT/NAME.json holds every number with the calls
that made them, OUT/NAME.md the table or figure beside the paper's numbers (docs/experiments.md).
"""
import argparse
import concurrent.futures as cf
import contextlib
import dataclasses
import json
import math
import multiprocessing
import os
import platform
import shlex
import sys
import time
from unittest import mock

import numpy as np

import baselines as bl
import bench
import episodes as ep
import evaluation
import paper
import plots
import sims
import swarmnet as sn

# ---- 1. Scales ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Scale:
    """How big an experiment is: data sizes, the training budget, and what it costs."""
    episodes: int               # episodes per file of table1 and table2 (80% trained on)
    epochs: tuple               # epochs of the curriculum's stages at `horizons`
    horizons: tuple             # the curriculum's horizons (NRI-trained models: equal work at 10)
    samples: tuple              # `samples`: training demonstrations of each model
    test_episodes: int          # `samples`: the one fresh test file every model is measured on
    changes: tuple = ()         # Config fields of every training, (name, value) pairs (tiny: narrow layers)
    lstm_changes: tuple = ()    # ... and of the LSTM's
    sizes: tuple = (3, 5, 7, 10, 20, 40)     # `sizes`: the swarm sizes evaluated (the authors')
    size_episodes: int = 100    # `sizes`: fresh episodes per size
    tune_episodes: int = 100    # `sizes`: episodes of each larger size to fine-tune on
    tune_horizons: tuple = (1, 3)            # ... and the fine-tuning's short curriculum
    tune_epochs: tuple = (2, 1)
    about: str = ""             # what it costs, measured


SCALES = {
    "tiny": Scale(episodes=20, epochs=(1,), horizons=(1,), samples=(16, 24), test_episodes=6,
                  changes=(("edge", (8,)), ("node", (8,))), lstm_changes=(("hidden", (8,)),), sizes=(3, 5, 7),
                  size_episodes=4, tune_episodes=10, tune_horizons=(1,), tune_epochs=(1,),
                  about="seconds; for the tests only (its numbers mean nothing)"),
    "small": Scale(episodes=1000, epochs=(2, 1, 1, 2), horizons=(1, 3, 5, 10), samples=(1000, 2000, 4000, 8000),
                   test_episodes=500, about="each experiment within about two hours on two cores with --seeds 1"),
    "hour": Scale(episodes=20000, epochs=(2, 1, 1, 2), horizons=(1, 3, 5, 10), samples=(4000, 8000, 16000),
                  test_episodes=2000, about="20 times the small scale's data: half an hour (the chaser) to two hours "
                                            "(Boids, Helbing) of one thread for each SwarmNet (like-for-like)"),
    "paper": Scale(episodes=50000, epochs=sn.Config.epochs, horizons=sn.Config.horizons,
                   samples=(1000, 2000, 5000, 10000, 20000, 50000, 100000), test_episodes=5000,
                   size_episodes=1000, tune_episodes=5000, tune_horizons=sn.Config.horizons, tune_epochs=(2, 1, 1, 1),
                   about="the paper's 50,000 demonstrations: days of CPU on two cores (docs/experiments.md)"),
}

NAMES = {"nri": "Kipf's NRI", "lstm": "LSTM", "swarmnet-no-context": "SwarmNet", "swarmnet": "SwarmNet (Context)",
         "decoder": "Decoder", "decoder-context": "Decoder (Context)", "decoder-conv": "Decoder+Conv1D",
         "decoder-conv-context": "Decoder+Conv1D (Context)", "copy_last": "copy last state",
         "constant_velocity": "constant velocity"}
SIMULATORS = {"boids": "Boids", "social": "Helbing", "chaser": "Chaser"}
VARIANT_NAMES = {"authors": "the authors' variant (the paper's data)", "ours": "our variant"}
HORIZONS = (5, 40)
SAMPLE_HORIZONS = (1, 5, 10, 20, 40)
SAMPLE_LABELS = {h: f"{h} step{'s' * (h > 1)}" for h in SAMPLE_HORIZONS}
TABLE1_ARCHS = ("nri", "lstm", "swarmnet-no-context", "swarmnet")
BASELINE_ROWS = ("copy_last", "constant_velocity")              # the rows of every table that need no training
NRI_TRAINED = {"nri", "decoder", "decoder-context", "decoder-conv", "decoder-conv-context"}


# ---- 2. Steps: the files an experiment makes --------------------------------------------------


class ExperimentError(RuntimeError):
    """A step failed; the files of the steps before it are kept."""


@dataclasses.dataclass
class Step:
    """One file an experiment makes: `out`, made by MAKERS[kind](out, **args) from the files in
    `needs`; `work` is the window-steps it trains, from which the time left is estimated."""
    kind: str                   # "data", "train" (a checkpoint), "eval" or "sizes" (JSON)
    out: str
    args: dict
    needs: tuple = ()
    work: float = 0.0
    label: str = ""

    @property
    def command(self):
        """The call that makes it, as NAME.json and NAME.md record it."""
        given = "".join(f", {key}={value!r}" for key, value in self.args.items())
        return f"experiments.{MAKERS[self.kind].__name__}({self.out!r}{given})"


def make_data(out, simulator, variant, episodes, seed, agents=5, graph="all", dt=0.3, log=print):
    """The episode file of `simulator` with its default obstacles and steps (sims.simulate); a
    chaser's with graph "chase" has each episode's chase graph as its edges (sims.with_chase_graph)."""
    started = time.perf_counter()
    data = sims.simulate(simulator, episodes, agents=agents, seed=seed, variant=variant, dt=dt)
    ep.save(out, sims.with_chase_graph(data) if graph == "chase" else data)
    log(f"  wrote {out} in {sn.clock(time.perf_counter() - started)}")


def train_model(out, data, seed, epochs, horizons=None, arch="swarmnet", changes=(), init=None, max_minutes=None,
                log=print):
    """A checkpoint of baselines' `arch` (or `init` fine-tuned) trained on the files `data` with the
    Config fields `changes`; a finished checkpoint at `out` is kept (a plan's command run twice
    trains once), an unfinished one resumed, a damaged one trained afresh, and `max_minutes` stops
    the training cleanly, resumable."""
    exists = os.path.exists(out)
    finished = _finished(out) if exists else None
    if finished is True:
        log(f"  {out} is trained already: kept")
        training_record(out, arch, init)
        return sn.load_checkpoint(out, bl.KINDS)
    files = [ep.load(path) for path in data]
    if finished is False:
        log(f"  resuming {out}")
        model = sn.resume(out, files, max_minutes, log, bl.KINDS)
    else:
        if exists:
            log(f"  {out} cannot be read as a checkpoint: training it afresh")
        start = None if init is None else sn.load_checkpoint(init, bl.KINDS)
        config = bl.arch_config(arch) if start is None else start.config
        config = dataclasses.replace(config, **dict(changes)).with_curriculum(horizons, epochs).check()
        model = sn.train(files, config, seed, out, max_minutes=max_minutes, log=log, init=start)
    if _finished(out):
        training_record(out, arch, init, rewrite=True)             # not a record of a training it replaced
    return model


def evaluate_model(out, model, data, horizons, log=print):
    """The evaluation table of checkpoint `model` on `data` (its test split if trained on it)."""
    checkpoint, episodes = sn.load_checkpoint(model, bl.KINDS), ep.load(data)
    held_out = evaluation.held_out_episodes(checkpoint, episodes, log)
    table = evaluation.evaluate(checkpoint, episodes, held_out, tuple(horizons))
    _write_json(out, {**table, "paper": evaluation.paper_reference(episodes)})


def evaluate_on_sizes(out, models, sizes, horizons, episodes, seed=11, log=print):
    """Every checkpoint of `models` on the same fresh episodes of each swarm size, and the picture."""
    checkpoints = [sn.load_checkpoint(path, bl.KINDS) for path in models]
    tables = evaluation.evaluate_sizes(checkpoints, sizes, tuple(horizons), episodes, seed, log)
    picture = os.path.splitext(out)[0] + ".png"
    plots.plot_sizes(tables, models, picture, f"{episodes} fresh episodes per size (seed {seed})")
    _write_json(out, {"sizes": tables[0], "plot": picture} if len(models) == 1 else
                {"models": dict(zip(models, tables)), "plot": picture})


def measure_walls(out, data, log=print):
    """How much of the authors' social-force acceleration on `data`'s agents comes from the walls
    (which are not nodes, so no model is told of them): |a - a without walls| / |a| per agent-step."""
    episodes = ep.load(data)
    states = np.asarray(episodes["states"], dtype=np.float64)
    kind = np.asarray(episodes["node_kind"])
    E, T, _, _ = states.shape
    agents = states[:, :, kind == ep.AGENT].reshape(E * T, -1, 4)
    goal = states[:, :, kind == ep.GOAL][:, :, 0, :2].reshape(E * T, 2)
    obstacles = states[:, :, kind == ep.OBSTACLE, :2].reshape(E * T, -1, 2)
    p = sims.AuthorsSocialParams()
    walls_away = dataclasses.replace(p, wall=1e9)                  # the same rule with the walls out of reach
    full, without = (sims.authors_social_acceleration(agents[..., :2], agents[..., 2:], goal, obstacles, q)
                     for q in (p, walls_away))
    share = np.linalg.norm(full - without, axis=-1) / np.maximum(np.linalg.norm(full, axis=-1), 1e-9)
    _write_json(out, {"agent_steps": int(share.size), "mean": float(share.mean()),
                      "p99.9": float(np.percentile(share, 99.9)), "above_1%": float((share > 0.01).mean())})


MAKERS = {"data": make_data, "train": train_model, "eval": evaluate_model, "sizes": evaluate_on_sizes,
          "walls": measure_walls}


def data_step(work, simulator, variant, episodes, seed, agents=5, graph="all", dt=0.3):
    """The episode file of `simulator` (its default obstacles; 5 agents unless told; every pair of
    agents as the graph, or the chaser's chase graph; a state every 0.3 s, the authors', unless told)."""
    size = "" if agents == 5 else f"-a{agents}"
    chase, other_dt = graph == "chase", dt != 0.3
    out = os.path.join(work, f"{simulator}-{variant}{size}{'-chase' * chase}{f'-dt{dt}' * other_dt}-{episodes}"
                             f"-seed{seed}.npz")
    args = dict(simulator=simulator, variant=variant, episodes=episodes, seed=seed, agents=agents)
    return Step("data", out, {**args, **({"graph": graph} if chase else {}), **({"dt": dt} if other_dt else {})},
                label=f"{episodes:,} episodes of {SIMULATORS[simulator]} ({variant}, {agents} agents"
                      f"{', the chase graph' * chase}{f', every {dt} s' * other_dt})")


def curriculum(arch, scale):
    """(horizons, epochs) of `arch` at `scale`: for NRI-trained models one stage of the same work at
    NRI's segments (baselines.nri_training)."""
    if arch in NRI_TRAINED:
        base = dataclasses.replace(sn.CONFIGS["default"], horizons=scale.horizons, epochs=scale.epochs)
        return None, bl.nri_training(base)["epochs"]
    return scale.horizons, scale.epochs


def window_steps(horizons, epochs):
    """Window-steps trained per training window: each horizon (None: NRI's segment) times its epochs."""
    return sum(h * e for h, e in zip(horizons or (bl.NRI_SEGMENT,), epochs))


def train_step(work, arch, data, episodes, seed, scale, changes=(), stem=None):
    """Train `arch` on the file(s) `data` (`episodes` in all) with the Config fields `changes`;
    `stem` names the checkpoint (default: after the data file)."""
    files = [data] if isinstance(data, str) else list(data)
    stem = stem or os.path.splitext(os.path.basename(files[0]))[0]
    flags = {field: flag[2:] for flag, field in bl.NRI_FLAGS.items()}          # NRI's fields named as flags
    suffix = "".join(f"{flags.get(name, name).replace('-', '')}{_as_text(value)}" for name, value in changes)
    out = os.path.join(work, f"{stem}__{arch}{suffix}__e{_as_text(scale.epochs)}__seed{seed}.npz")
    horizons, epochs = curriculum(arch, scale)
    changes = tuple(changes) + scale.changes + (scale.lstm_changes if arch == "lstm" else ())
    return Step("train", out, dict(data=files, seed=seed, epochs=epochs, horizons=horizons, arch=arch,
                                   changes=changes), tuple(files), work=0.8 * episodes * window_steps(horizons, epochs),
                label=f"{NAMES[arch]} on {stem}, seed {seed}")


def _as_text(value):
    return "-".join(map(str, value)) if isinstance(value, tuple) else str(value)


def eval_step(model, data, horizons):
    """Evaluate checkpoint `model` on `data` (its test split if it is the training file)."""
    out = os.path.splitext(model)[0] + "__on__" + os.path.splitext(os.path.basename(data))[0] \
        + "__steps" + "-".join(map(str, horizons)) + ".json"
    return Step("eval", out, dict(model=model, data=data, horizons=tuple(horizons)), (model, data),
                label=f"evaluate {os.path.basename(model)}")


def tune_step(model, data, agents, scale):
    """Fine-tune the node decoder and read-out of `model` on `data` of `agents` agents (the authors' transfer)."""
    out = os.path.splitext(model)[0] + f"__tuned{agents}.npz"
    work_done = 0.8 * scale.tune_episodes * window_steps(scale.tune_horizons, scale.tune_epochs)
    return Step("train", out, dict(data=[data], seed=0, epochs=scale.tune_epochs, horizons=scale.tune_horizons,
                                   init=model, changes=(("trainable", ("node", "out")),)), (model, data),
                work=work_done * agents * (agents - 1) / 20,   # edges, against 5 agents'
                label=f"fine-tune {os.path.basename(model)} on {agents} agents")


def sizes_eval_step(models, sizes, scale, out):
    """Every model on the same fresh episodes of each size."""
    return Step("sizes", out, dict(models=list(models), sizes=tuple(sizes), horizons=HORIZONS,
                                   episodes=scale.size_episodes), tuple(models),
                label=f"evaluate {len(models)} model(s) on {', '.join(map(str, sizes))} agents")


def _write_json(path, value):
    """Write JSON beside its target and rename: a file that exists is always whole."""
    partial = f"{path}.partial-{os.getpid()}"
    with open(partial, "w") as f:
        json.dump(value, f, indent=1)
    os.replace(partial, path)


def _finished(checkpoint):
    try:
        return sn.load_training_state(checkpoint, bl.KINDS)[1].finished
    except (ValueError, OSError):
        return None                                                # unreadable: train it afresh


def _made(step):
    """Whether what `step` makes is there (a training: finished)."""
    return _finished(step.out) is True if step.kind == "train" else os.path.exists(step.out)


def _paths(plan):
    """Every file a report reads: the strings anywhere in its plan."""
    if isinstance(plan, str):
        return {plan}
    if isinstance(plan, dict):
        plan = plan.values()
    elif not isinstance(plan, (list, tuple)):
        return set()                                               # a number, such as figure 8's demonstrations
    return set().union(*map(_paths, plan))


def needed(steps, plan):
    """The steps whose files the report reads, and those that a step still to make reads: an
    evaluation that is made needs neither its checkpoint nor its data, so a run whose JSON files
    are kept (they are committed; checkpoints and data are not) collects without training again."""
    wanted, keep = _paths(plan), []
    for step in reversed(steps):                                   # every step comes after those it reads
        if step.out in wanted:
            keep.append(step)
            wanted.update(step.needs if not _made(step) else ())
    return keep[::-1]


def training_record(checkpoint, arch="swarmnet", init=None, rewrite=False):
    """{"seconds", "kind", "model"} of the finished training at `checkpoint` (of `arch`, or `init`
    fine-tuned), kept as JSON beside it (written from it when missing, or when `rewrite` after a
    training), so that a run reads it without the checkpoint."""
    path = os.path.splitext(checkpoint)[0] + ".json"
    if rewrite or not os.path.exists(path):
        model = sn.load_checkpoint(checkpoint, bl.KINDS)
        kind = arch if init is None else \
            f"{model.config.ARCH}, fine-tuned (only {', '.join(model.config.trainable)} train)"
        _write_json(path, {"seconds": round(model.info["history"][-1]["elapsed_s"], 1), "kind": kind,
                           "model": bl.describe(model.config)})
    with open(path) as f:
        return json.load(f)


def run_step(step, log=print):
    """Make what `step` makes, unless it is there: returns (what it made, whether it ran)."""
    ran = not _made(step)
    if ran:
        MAKERS[step.kind](step.out, **step.args, log=log)
    if step.kind in ("eval", "sizes", "walls"):
        with open(step.out) as f:
            return json.load(f), ran
    return step.out, ran


def time_left(left, done_work, spent, workers=1):
    """", about 4m07s left": the work `left` at the rate of this run's trainings (`done_work` in `spent` s)."""
    return f", about {sn.clock(left * spent / (done_work * workers))} left" if done_work and spent and left else ""


def all_done(name, steps, started, how=""):
    """A run's last line: its steps, the time since `started` and the window-steps it trained."""
    total = sum(s.work for s in steps)
    return (f"[{name}] all {len(steps)} steps done in {sn.clock(time.perf_counter() - started)}{how}"
            + (f" ({total:,.0f} window-steps of training)" if total else ""))


def run_steps(name, steps, log=print, jobs=1):
    """Run every step, saying the time left from this run's trainings; {step.out: result}. With
    `jobs` > 1 the steps run in that many worker processes (run_parallel)."""
    if jobs > 1:
        return run_parallel(name, steps, jobs, log)
    results, started, done_work, spent = {}, time.perf_counter(), 0.0, 0.0
    for i, step in enumerate(steps, 1):
        eta = time_left(sum(s.work for s in steps[i - 1:]), done_work, spent)
        log(f"[{name} {i}/{len(steps)}] {step.label}  ({sn.clock(time.perf_counter() - started)} elapsed{eta})")
        t0 = time.perf_counter()
        results[step.out], ran = run_step(step, log)
        if ran and step.work:
            done_work, spent = done_work + step.work, spent + time.perf_counter() - t0
        elif not ran and step.kind != "data":
            log("  already made: read back")
    log(all_done(name, steps, started))
    return results


def step_log(step):
    """The file a worker process writes a step's printed output to."""
    return os.path.splitext(step.out)[0] + ".log"


def _run_in_worker(step):
    """run_step in a worker process, its output appended to step_log(step); (result, ran, seconds)."""
    t0 = time.perf_counter()
    with open(step_log(step), "a", buffering=1) as f, contextlib.redirect_stdout(f), contextlib.redirect_stderr(f):
        try:
            result, ran = run_step(step, log=print)
        except Exception as err:
            print(f"error: {err}")                                 # the reason, beside the step's progress
            raise
    return result, ran, time.perf_counter() - t0


def _last_line(path):
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.path.getsize(path) - 4096))
            lines = f.read().decode(errors="replace").strip().splitlines()
        return lines[-1].strip() if lines else ""
    except OSError:
        return ""


THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def waves(steps):
    """The steps in waves: each step in the first wave after every step whose file it reads."""
    made_by = {step.out: i for i, step in enumerate(steps)}
    level = []
    for step in steps:
        level.append(1 + max((level[made_by[f]] for f in step.needs if f in made_by), default=-1))
    return [[s for s, n in zip(steps, level) if n == wave] for wave in range(max(level, default=-1) + 1)]


def ready_steps(waiting, done, made_here):
    """The steps of `waiting` whose files made in this run (`made_here`) are all `done`, evaluations
    first: they are short, and each one finishes a result that a stopped run would otherwise lack."""
    ready = [s for s in waiting if all(f in done or f not in made_here for f in s.needs)]
    return sorted(ready, key=lambda s: s.work > 0)                 # stable: otherwise in the steps' order


def _as_they_finish(pool, name, steps, done, jobs, stop, log, report_every):
    """Yield (step, future) of `steps` as each finishes, each started as soon as every step whose
    file it reads is in `done` (which the caller fills), at most `jobs` at once and none once
    `stop()`; logs each running step's last line when it moves on."""
    made_here = {s.out for s in steps} | set(done)
    waiting, running, reported = list(steps), {}, {}
    while running or (waiting and not stop()):
        for step in ready_steps(waiting, done, made_here)[:max(0, jobs - len(running))] if not stop() else ():
            waiting.remove(step)
            running[pool.submit(_run_in_worker, step)] = step
            log(f"[{name}] start: {step.label}  (output: {step_log(step)})")
        if not running:
            raise ExperimentError("no step can start: " + ", ".join(s.label for s in waiting))
        finished, _ = cf.wait(running, timeout=report_every, return_when=cf.FIRST_COMPLETED)
        for future in finished:
            yield running.pop(future), future
        for step in running.values() if not finished else ():
            line = _last_line(step_log(step))
            if line and line != reported.get(step.out):
                log(f"  running {step.label}: {line}")
                reported[step.out] = line


def worker_pool(jobs):
    """`jobs` spawned worker processes, each keeping freed memory for reuse as the command line does
    (bench.reuse_freed_memory): a training step's temporaries would otherwise fault in every step."""
    return cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                                  initializer=bench.reuse_freed_memory)


def run_parallel(name, steps, jobs, log=print, report_every=60.0):
    """run_steps over `jobs` spawned workers of one BLAS thread, each step as soon as the steps it
    reads are done; after a failure nothing new starts, the running steps finish and
    ExperimentError names it."""
    results, failed, started, done_work, spent = {}, [], time.perf_counter(), 0.0, 0.0
    # one BLAS thread per worker (each reads these at import), so that they share the cores instead of fighting
    one_blas_thread = mock.patch.dict(os.environ, dict.fromkeys(THREAD_VARIABLES, "1"))   # restored on leaving
    with one_blas_thread, worker_pool(jobs) as pool:
        for step in [s for s in steps if _made(s)]:                    # read back here: no worker needed
            results[step.out] = run_step(step, log)[0]
            if step.kind != "data":
                log(f"[{name}] already made: read back: {step.label}")
        for step, future in _as_they_finish(pool, name, [s for s in steps if s.out not in results], results,
                                            jobs, lambda: failed, log, report_every):
            try:
                results[step.out], ran, seconds = future.result()
            except Exception as err:                                   # the step's own error, or a dead worker
                failed.append(f"{step.label}: {err} (its output: {step_log(step)})")
                log(f"[{name}] FAILED: {failed[-1]}")
                continue
            if ran and step.work:
                done_work, spent = done_work + step.work, spent + seconds
            eta = time_left(sum(s.work for s in steps if s.out not in results), done_work, spent, jobs)
            log(f"[{name}] done in {sn.clock(seconds)}: {step.label}  ({len(results)} of {len(steps)} steps "
                f"done, {sn.clock(time.perf_counter() - started)} elapsed{eta})")
        if failed:
            raise ExperimentError(f"{len(failed)} step(s) failed: " + "; ".join(failed) + f". The "
                                  f"{len(results)} finished steps are kept: rerun the same command to go on.")
    log(all_done(name, steps, started, f" with {jobs} workers"))
    return results


# ---- 3. Combining seeds -----------------------------------------------------------------------

def mean_std(values):
    """{"mean", "std" (sample, ddof 1; None for one value), "values"}."""
    values = [float(v) for v in values]
    return {"mean": float(np.mean(values)), "std": float(np.std(values, ddof=1)) if len(values) > 1 else None,
            "values": values}


def seed_stats(tables, method, horizons):
    """{convention: {horizon: mean_std}} of `method` over eval `tables`, one per seed."""
    return {c: {h: mean_std(t["horizons"][str(h)][c][method] for t in tables) for h in horizons}
            for c in ("ours", "authors")}


def rows_from_tables(tables_by_arch, horizons):
    """{arch: [eval tables, one per seed]} -> {method: {convention: {horizon: mean_std}}}; the
    BASELINE_ROWS from the first table, whose test episodes every seed shares."""
    rows = {arch: seed_stats(tables, "swarmnet", horizons) for arch, tables in tables_by_arch.items()}
    first = next(iter(tables_by_arch.values()))[0]
    rows.update({method: seed_stats([first], method, horizons) for method in BASELINE_ROWS})
    return rows


def _cell(stat, paper=None):
    text = f"{stat['mean']:.4g}" + (f" ± {stat['std']:.2g}" if stat["std"] is not None else "")
    return text + (f" ({paper[0]:.4g} ± {paper[1]:.2g})" if paper is not None else "")


def table_lines(title, header, rows):
    """A markdown section: `title`, then a table of `rows` (lists of cells) under `header`."""
    return [title, "", "| " + " | ".join(header) + " |", "|---" * len(header) + "|",
            *("| " + " | ".join(row) + " |" for row in rows), ""]


def environment():
    """Package versions and the machine, for the JSON."""
    import matplotlib
    import scipy
    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "matplotlib": matplotlib.__version__, "machine": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "memory_gib": round(ep.machine_memory() / 2 ** 30, 1),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}


# ---- 4. The experiments -----------------------------------------------------------------------

def table1_steps(work, scale, seeds):
    """Table I: NRI, the LSTM, SwarmNet with and without context on every simulator and variant
    (Chaser has no context to remove: its SwarmNet is trained once)."""
    steps, plan = [], {}
    for variant in ("authors", "ours"):
        for simulator in SIMULATORS:
            data = data_step(work, simulator, variant, scale.episodes, 0)
            steps.append(data)
            for arch in ["nri", "lstm", "swarmnet"] + ([] if simulator == "chaser" else ["swarmnet-no-context"]):
                extra = (("types", 2),) if arch == "nri" and simulator == "chaser" else ()
                for seed in range(seeds):
                    train = train_step(work, arch, data.out, scale.episodes, seed, scale, extra)
                    steps += [train, eval_step(train.out, data.out, HORIZONS)]
                    plan.setdefault((variant, simulator, arch), []).append(steps[-1].out)
    return steps, plan


def table2_steps(work, scale, seeds):
    """Table II: the ladder from Kipf's decoder to SwarmNet (Context), and NRI, on the authors' Boids."""
    data = data_step(work, "boids", "authors", scale.episodes, 0)
    steps, plan = [data], {}
    for arch in paper.TABLE2:
        for seed in range(seeds):
            train = train_step(work, arch, data.out, scale.episodes, seed, scale)
            steps += [train, eval_step(train.out, data.out, HORIZONS)]
            plan.setdefault(arch, []).append(steps[-1].out)
    return steps, plan


def samples_steps(work, scale, seeds):
    """The training-set-size figure: SwarmNet (Context) trained on n demonstrations (n / 0.8 episodes:
    80% of a file is trained on), all measured on one fresh test file."""
    test = data_step(work, "boids", "authors", scale.test_episodes, 1)
    steps, plan = [test], {}
    for n in scale.samples:
        data = data_step(work, "boids", "authors", math.ceil(n / 0.8), 0)
        steps.append(data)
        for seed in range(seeds):
            train = train_step(work, "swarmnet", data.out, math.ceil(n / 0.8), seed, scale)
            steps += [train, eval_step(train.out, test.out, SAMPLE_HORIZONS)]
            plan.setdefault(n, []).append(steps[-1].out)
    return steps, plan


CHASER_ROWS = {"swarmnet-chase": "SwarmNet (Context), given the chase graph (the paper's)",
               "swarmnet-all-pairs": "SwarmNet (Context), given every agent pair (as in Table I)"}


def chaser_steps(work, scale, seeds):
    """The chaser's SwarmNet (Context) given each episode's true chase graph, as the paper's was,
    beside the same model given every agent pair (Table I's own steps, shared with it), both variants."""
    steps, plan = [], {}
    for variant in ("authors", "ours"):
        for graph, row in zip(("chase", "all"), CHASER_ROWS):
            data = data_step(work, "chaser", variant, scale.episodes, 0, graph=graph)
            steps.append(data)
            for seed in range(seeds):
                train = train_step(work, "swarmnet", data.out, scale.episodes, seed, scale)
                steps += [train, eval_step(train.out, data.out, HORIZONS)]
                plan.setdefault((variant, row), []).append(steps[-1].out)
    return steps, plan


LIKE_ROWS = {"boids": "Boids", "social": "Helbing", "chaser-chase": "Chaser, given the chase graph (the paper's)",
             "chaser-all-pairs": "Chaser, given every agent pair"}
LIKE_VARIANTS = ("authors", "ours")                 # the paper's cells are of the first; ours goes beside them


def like_key(variant, row):
    """A like-for-like row's key in the file: the authors' variant's as the paper's cell, ours prefixed."""
    return row if variant == "authors" else f"{variant}-{row}"


def like_steps(work, scale, seeds):
    """Table I's SwarmNet (Context) like for like on the authors' variant: Boids, Helbing, and the
    chaser given each episode's chase graph as the paper's was, beside it given every agent pair;
    the same on our variant beside them."""
    steps, plan = [], {}
    for variant in LIKE_VARIANTS:
        for row in LIKE_ROWS:
            simulator, _, graph = row.partition("-")
            data = data_step(work, simulator, variant, scale.episodes, 0, graph="chase" if graph == "chase" else "all")
            steps.append(data)
            for seed in range(seeds):
                train = train_step(work, "swarmnet", data.out, scale.episodes, seed, scale)
                steps += [train, eval_step(train.out, data.out, HORIZONS)]
                plan.setdefault(like_key(variant, row), []).append(steps[-1].out)
    return steps, plan


# What might hold SwarmNet back on Helbing, each one change to Table I's training (a row of `helbing`):
# (the row, what it changes, times the scale's episodes, times its epochs at horizon 1, Config changes).
HELBING_ROWS = (("default", "Table I's SwarmNet (Context)", 1, 1, ()),
                ("epochs-at-1", "4 times the epochs at horizon 1", 1, 4, ()),
                ("readout-change", "the paper's read-out (the change of all four components)", 1, 1,
                 (("readout", "change"),)),
                ("no-input-noise", "no input noise", 1, 1, (("input_noise", 0.0),)),
                ("wider", "the paper's edge widths 256, 256, 128", 1, 1, (("edge", (256, 256, 128)),)),
                ("data-4x", "4 times the training episodes", 4, 1, ()))


# Other seconds between recorded states the paper's Helbing data might have had (the authors' code: 0.3).
HELBING_DTS = (0.1, 0.05)


def helbing_steps(work, scale, seeds):
    """SwarmNet (Context) on the authors' Helbing with one change each (HELBING_ROWS), all measured
    on one fresh test file at horizons 1 to 40, so that the one-step fit and the rollout are apart;
    then Table I's training on data recorded at each of HELBING_DTS, measured at that dt, and the
    walls' share of the acceleration on the test file."""
    test = data_step(work, "social", "authors", scale.test_episodes, 1)
    walls = Step("walls", os.path.splitext(test.out)[0] + "__walls.json", dict(data=test.out), (test.out,),
                 label="the walls' share of the acceleration")
    steps, plan = [test, walls], {"walls": walls.out}
    for row, _, times, first, changes in HELBING_ROWS:
        data = data_step(work, "social", "authors", times * scale.episodes, 0)
        steps += [] if any(s.out == data.out for s in steps) else [data]
        epochs = (first * scale.epochs[0],) + scale.epochs[1:]
        for seed in range(seeds):
            train = train_step(work, "swarmnet", data.out, times * scale.episodes, seed,
                               dataclasses.replace(scale, epochs=epochs), changes)
            steps += [train, eval_step(train.out, test.out, SAMPLE_HORIZONS)]
            plan.setdefault(row, []).append(steps[-1].out)
    for dt in HELBING_DTS:
        data, dt_test = (data_step(work, "social", "authors", n, seed, dt=dt)
                         for n, seed in ((scale.episodes, 0), (scale.test_episodes, 1)))
        steps += [data, dt_test]
        for seed in range(seeds):
            train = train_step(work, "swarmnet", data.out, scale.episodes, seed, scale)
            steps += [train, eval_step(train.out, dt_test.out, SAMPLE_HORIZONS)]
            plan.setdefault(f"dt-{dt}", []).append(steps[-1].out)
    return steps, plan


MIX = (3, 5, 7, 10, 20)


def sizes_steps(work, scale, seeds):
    """One model for any swarm size: SwarmNet (Context) on 5 agents and on a mix of MIX, evaluated on
    every size of `scale.sizes`, then fine-tuned on each size above 5 and evaluated there again."""
    single = data_step(work, "boids", "ours", scale.episodes, 0)
    per_size = max(10, scale.episodes // len(MIX))
    mix = [data_step(work, "boids", "ours", per_size, 100 + n, agents=n) for n in MIX]
    larger = [n for n in scale.sizes if n > 5]
    tune_data = {n: data_step(work, "boids", "ours", scale.tune_episodes, 200 + n, agents=n) for n in larger}
    steps, plan = [single, *mix, *tune_data.values()], {"before": [], "tuned": {}}
    for seed in range(seeds):
        models = [train_step(work, "swarmnet", single.out, scale.episodes, seed, scale),
                  train_step(work, "swarmnet", [m.out for m in mix], len(MIX) * per_size, seed, scale,
                             stem=f"boids-ours-mix{_as_text(MIX)}")]
        before = sizes_eval_step([m.out for m in models], scale.sizes, scale,
                                 os.path.join(work, f"sizes__seed{seed}__{os.path.basename(models[0].out)[:-4]}.json"))
        steps += [*models, before]
        plan["before"].append(before.out)
        for kind, model in zip(("single", "mix"), models):
            for n in larger:
                tune = tune_step(model.out, tune_data[n].out, n, scale)
                steps += [tune, sizes_eval_step([tune.out], [n], scale, os.path.splitext(tune.out)[0] + "__sizes.json")]
                plan["tuned"].setdefault((kind, n), []).append(steps[-1].out)
    return steps, plan


# The paper's pictures of predicted paths (`figures`), each from other experiments' own steps.

SHIFTS = (0.0, 4.0, 8.0, 12.0)      # Fig. 6: the obstacle moved right by half its radius (8) each time, arena units
FIG8_EPISODES, FIG10_EPISODES = 4, 2                # Fig. 8's test episodes; Fig. 10's, SwarmNet's beside NRI's
HIGHLIGHT = (0, 1)                  # the two agents drawn alone in the bottom rows (the agents' places)
DEMONSTRATIONS = 1000               # Fig. 8's model: the samples experiment's nearest to it


def borrowed(steps, data, arch):
    """Another experiment's step that makes the file `data`, and its trainings of `arch` on that
    file alone, one per seed: the same Steps, so that their files are shared."""
    made = next(s for s in steps if s.out == data)
    return made, [s for s in steps if s.kind == "train" and s.args.get("arch") == arch and s.args["data"] == [data]]


def figures_steps(work, scale, seeds):
    """Figs. 6, 8 and 10 from other experiments' steps: Table I's SwarmNet (Context) on the authors'
    Boids; the samples experiment's model of the demonstrations nearest 1,000 and its test file;
    Table I's NRI on the chaser (every pair) and the chaser experiment's SwarmNet given the chase graph."""
    (table1, _), (samples, _), (chaser, _) = (make(work, scale, seeds) for make in
                                              (table1_steps, samples_steps, chaser_steps))
    n = min(scale.samples, key=lambda k: abs(k - DEMONSTRATIONS))
    boids, fig6 = borrowed(table1, data_step(work, "boids", "authors", scale.episodes, 0).out, "swarmnet")
    few, fig8 = borrowed(samples, data_step(work, "boids", "authors", math.ceil(n / 0.8), 0).out, "swarmnet")
    test = next(s for s in samples if s.out == data_step(work, "boids", "authors", scale.test_episodes, 1).out)
    pairs, nri = borrowed(table1, data_step(work, "chaser", "authors", scale.episodes, 0).out, "nri")
    chase, swarmnet = borrowed(chaser, data_step(work, "chaser", "authors", scale.episodes, 0, graph="chase").out,
                               "swarmnet")
    paths = lambda trainings: [s.out for s in trainings]
    plan = {"fig6": (boids.out, paths(fig6)), "fig8": (test.out, n, paths(fig8)),
            "fig10": (chase.out, pairs.out, paths(swarmnet), paths(nri))}
    return [boids, few, test, pairs, chase, *fig6, *fig8, *nri, *swarmnet], plan


# ---- 5. Reports: NAME.json and NAME.md ---------------------------------------------------------

def table1_report(plan, results):
    rows = {}
    for variant in ("authors", "ours"):
        for simulator in SIMULATORS:
            tables = {arch: [results[p] for p in plan[(variant, simulator, arch)]]
                      for arch in TABLE1_ARCHS if (variant, simulator, arch) in plan}
            rows.setdefault(variant, {})[simulator] = rows_from_tables(tables, HORIZONS)
        chaser = rows[variant]["chaser"]
        chaser["swarmnet-no-context"] = chaser["swarmnet"]      # no context to remove: the same model, as in the paper
    lines = ["# Table I: normalised MSE at 5 and 40 steps", ""]
    header = ["method"] + [f"{SIMULATORS[s]}, {h} steps" for h in HORIZONS for s in SIMULATORS]
    for variant in ("authors", "ours"):
        for convention in ("authors", "ours"):
            like_for_like = variant == "authors" and convention == "authors"
            reference = paper.TABLE1 if like_for_like else {}
            cells = [[NAMES[method]] + [_cell(rows[variant][s][method][convention][h],
                                              reference.get(method, {}).get(s, {}).get(h))
                                        for h in HORIZONS for s in SIMULATORS]
                     for method in TABLE1_ARCHS + BASELINE_ROWS]
            lines += table_lines(f"## {VARIANT_NAMES[variant]}, {plots.CONVENTION_NAMES[convention]}"
                                 + (" (the paper's numbers in brackets: like for like)" if like_for_like else ""),
                                 header, cells)
    return {"rows": rows, "paper": paper.TABLE1}, lines


def table2_report(plan, results):
    rows = rows_from_tables({arch: [results[p] for p in paths] for arch, paths in plan.items()}, HORIZONS)
    lines = ["# Table II: from Kipf's decoder to SwarmNet, Boids of the authors' variant", ""]
    for convention in ("authors", "ours"):
        reference = paper.TABLE2 if convention == "authors" else {}
        cells = [[NAMES[method]] + [_cell(rows[method][convention][h], reference.get(method, {}).get(h))
                                    for h in HORIZONS] for method in tuple(paper.TABLE2) + BASELINE_ROWS]
        lines += table_lines(f"## {plots.CONVENTION_NAMES[convention]}" + (" (the paper's numbers in brackets)"
                                                                          if reference else ""),
                             ["method"] + [f"{h} steps" for h in HORIZONS], cells)
    return {"rows": rows, "paper": paper.TABLE2}, lines


def samples_report(plan, results, out_png):
    rows = {n: seed_stats([results[p] for p in paths], "swarmnet", SAMPLE_HORIZONS) for n, paths in plan.items()}
    plot_samples(rows, out_png)
    lines = ["# Error against the number of training demonstrations (SwarmNet (Context), the authors' Boids)", "",
             f"![error against training demonstrations]({os.path.basename(out_png)})", ""]
    for convention in ("authors", "ours"):
        cells = [[f"{n:,}"] + [_cell(row[convention][h]) for h in SAMPLE_HORIZONS] for n, row in rows.items()]
        lines += table_lines(f"## {plots.CONVENTION_NAMES[convention]}",
                             ["demonstrations"] + list(SAMPLE_LABELS.values()), cells)
    return {"rows": rows}, lines


def plot_samples(rows, out):
    """Error against training demonstrations, a line per horizon, a panel per convention."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    counts = list(rows)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), layout="constrained")
    for ax, convention in zip(axes, ("authors", "ours")):
        for h in SAMPLE_HORIZONS:
            stats = [rows[n][convention][h] for n in counts]
            ax.errorbar(counts, [s["mean"] for s in stats], yerr=[s["std"] or 0.0 for s in stats], marker="o",
                        capsize=3, label=SAMPLE_LABELS[h])
        ax.axvline(5000, color="grey", linestyle=":", label="5,000: the paper's long-horizon error\ngrows only below it")
        ax.set(xscale="log", yscale="log", xlabel="training demonstrations (episodes)",
               ylabel="normalised MSE", title=plots.CONVENTION_NAMES[convention])
        ax.set_xticks(counts, [f"{n:,}" for n in counts])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.yaxis.set_minor_locator(matplotlib.ticker.LogLocator(subs=(2, 3, 5)))
        ax.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center")
    fig.savefig(out, dpi=110)
    plt.close(fig)


def chaser_report(plan, results):
    rows = {variant: rows_from_tables({row: [results[p] for p in plan[(variant, row)]] for row in CHASER_ROWS},
                                      HORIZONS) for variant in ("authors", "ours")}
    reference = paper.TABLE1["swarmnet"]["chaser"]
    lines = ["# The chaser's graph: SwarmNet (Context) given the chase graph, or every agent pair", ""]
    for variant in ("authors", "ours"):
        for convention in ("authors", "ours"):
            like_for_like = variant == "authors" and convention == "authors"
            cells = [[CHASER_ROWS.get(method) or NAMES[method]]
                     + [_cell(rows[variant][method][convention][h],
                              reference[h] if like_for_like and method == "swarmnet-chase" else None) for h in HORIZONS]
                     for method in (*CHASER_ROWS, *BASELINE_ROWS)]
            lines += table_lines(f"## {VARIANT_NAMES[variant]}, {plots.CONVENTION_NAMES[convention]}"
                                 + (" (the paper's SwarmNet in brackets: like for like)" if like_for_like else ""),
                                 ["method"] + [f"{h} steps" for h in HORIZONS], cells)
    return {"rows": rows, "paper": {"swarmnet": {"chaser": reference}}}, lines


def helbing_report(plan, results):
    first = results[plan["default"][0]]
    tables = {row: [results[p] for p in paths] for row, paths in plan.items() if row != "walls"}
    rows = rows_from_tables({row: t for row, t in tables.items() if not row.startswith("dt-")}, SAMPLE_HORIZONS)
    labels = {row: what for row, what, *_ in HELBING_ROWS}
    for dt in HELBING_DTS:                                         # each with its own test file's baselines
        at_dt = rows_from_tables({"swarmnet": tables[f"dt-{dt}"]}, SAMPLE_HORIZONS)
        rows.update({f"{method}-dt{dt}": stats for method, stats in at_dt.items()})
        labels.update({f"{method}-dt{dt}": f"{NAMES[method]}, a state every {dt} s" for method in at_dt})
        labels[f"swarmnet-dt{dt}"] = f"Table I's training on data of a state every {dt} s"
    lines = ["# What holds SwarmNet back on Helbing: one change at a time (the authors' variant)", ""]
    for convention in ("authors", "ours"):
        cells = [[labels.get(row) or NAMES[row]] + [_cell(rows[row][convention][h]) for h in SAMPLE_HORIZONS]
                 for row in rows]
        lines += table_lines(f"## {plots.CONVENTION_NAMES[convention]}, on {first['episodes']} fresh test episodes "
                             "(those of another dt: made at that dt, the same seed)",
                             ["training"] + list(SAMPLE_LABELS.values()), cells)
    walls = results[plan["walls"]]
    lines += [f"The walls (not nodes) give on average {walls['mean']:.2g} of an agent's acceleration on the test "
              f"file ({walls['p99.9']:.2g} at the 99.9th percentile; {walls['above_1%']:.0%} of the "
              f"{walls['agent_steps']:,} agent-steps above 1%).", ""]
    return {"rows": rows, "labels": labels, "walls": walls}, lines


def like_report(plan, results):
    rows = {key: rows_from_tables({"swarmnet": [results[p] for p in paths]}, HORIZONS) for key, paths in plan.items()}
    reference = paper.TABLE1["swarmnet"]
    lines = ["# Table I like for like: SwarmNet (Context) on the authors' variant, against the paper, "
             "and on our variant beside it", ""]
    for variant in LIKE_VARIANTS:
        for convention in ("authors", "ours"):
            cells = []
            for row, label in LIKE_ROWS.items():
                simulator, key = row.partition("-")[0], like_key(variant, row)
                like = variant == "authors" and convention == "authors" and row != "chaser-all-pairs"
                paper_cells = reference[simulator] if like else {}
                cells += [[f"{label}: {NAMES[method]}" if method != "swarmnet" else label]
                          + [_cell(rows[key][method][convention][h],
                                   paper_cells.get(h) if method == "swarmnet" else None) for h in HORIZONS]
                          for method in ("swarmnet",) + (BASELINE_ROWS if row != "chaser-all-pairs" else ())]
            in_brackets = " (the paper's SwarmNet (Context) in brackets)" if variant == convention == "authors" else ""
            lines += table_lines(f"## {VARIANT_NAMES[variant]}, {plots.CONVENTION_NAMES[convention]}{in_brackets}",
                                 ["swarm"] + [f"{h} steps" for h in HORIZONS], cells)
    return {"rows": rows, "paper": {"swarmnet": reference}}, lines


SIZE_ROWS = {"single": "trained on 5 agents", "mix": "trained on the mix of 3-20",
             "single_tuned": "5 agents, fine-tuned on that size", "mix_tuned": "the mix, fine-tuned on that size",
             "constant_velocity": "constant velocity"}


def sizes_report(plan, results, out_png):
    """{row: {agents: {convention: {horizon: mean_std}}}} and the table, before and after fine-tuning."""
    def size_rows(tables):                                          # [{agents: eval table}] -> stats
        return {n: seed_stats([t[str(n)] for t in tables], "swarmnet", HORIZONS)
                for n in sorted({int(n) for t in tables for n in t})}
    before = [results[p]["models"] for p in plan["before"]]
    single, mix = before[0]                                         # the two models' checkpoints
    rows = {"single": size_rows([b[single] for b in before]), "mix": size_rows([b[mix] for b in before]),
            "constant_velocity": {int(n): seed_stats([t], "constant_velocity", HORIZONS)
                                  for n, t in before[0][single].items()}}
    for kind in ("single", "mix"):
        rows[f"{kind}_tuned"] = {n: size_rows([results[p]["sizes"] for p in evaluations])[n]
                                 for (k, n), evaluations in plan["tuned"].items() if k == kind}
    # the figure: the means over the seeds, in the shape plot_sizes reads
    as_tables = lambda stats: {n: {"horizons": {h: {c: {"swarmnet": stats[n][c][h]["mean"],
                                                        "constant_velocity": rows["constant_velocity"][n][c][h]["mean"]}
                                                    for c in ("ours", "authors")} for h in HORIZONS}} for n in stats}
    order = ("single", "mix", "single_tuned", "mix_tuned")
    plots.plot_sizes([as_tables(rows[r]) for r in order], [SIZE_ROWS[r] for r in order], out_png,
                     "SwarmNet (Context) on our Boids: error against swarm size, before and after fine-tuning")
    sizes = sorted(rows["single"])
    lines = ["# One model for any swarm size (our Boids variant)", "",
             f"![error against swarm size]({os.path.basename(out_png)})", ""]
    for convention in ("ours", "authors"):
        cells = [[label] + [" / ".join(_cell(rows[row][n][convention][h]) for h in HORIZONS) if n in rows[row] else ""
                            for n in sizes] for row, label in SIZE_ROWS.items()]
        lines += table_lines(f"## {plots.CONVENTION_NAMES[convention]}: 5 / 40 steps",
                             ["model"] + [f"{n} agents" for n in sizes], cells)
    return {"rows": rows}, lines


FIG8_ROWS = {"predicted": "SwarmNet (Context)'s predictions", "truth": "the truth (the authors' simulator), the control"}
FIG10_ROWS = {"swarmnet": "SwarmNet (Context), given the chase graph", "nri": "Kipf's NRI, given every pair (2 edge types)"}


def shift_label(shift):
    """A row of Fig. 6's table: the obstacle as recorded, or how far it was moved."""
    return "the obstacle as recorded" if shift == 0 else f"the obstacle {shift:g} further right"


def in_the_way_first(data, episodes, count, step):
    """`count` of `episodes`, in order, those whose obstacle stands in the flock's way at `step`
    first: the pictures are of going round it."""
    blocked = [int(e) for e in episodes if evaluation.obstacle_in_the_way(data, int(e), step)]
    return (blocked + [int(e) for e in episodes if int(e) not in blocked])[:count]


def _distance(a, b):
    """Distances between the positions of states (..., 4) a and b: (...)."""
    return np.linalg.norm(np.asarray(a, dtype=np.float64)[..., :2] - np.asarray(b, dtype=np.float64)[..., :2], axis=-1)


def _load(paths):
    return [sn.load_checkpoint(path, bl.KINDS) for path in paths]


def figure6(data_path, models, out):
    """Fig. 6: a test episode of the authors' Boids whose obstacle is in the flock's way, the
    obstacle moved right by each of SHIFTS in the given states and the truth (the simulator run on
    from the last given state with the obstacle there): {"episode", "shifts": {shift: numbers}}."""
    data, checkpoints = ep.load(data_path), _load(models)
    W = checkpoints[0].config.window
    episode = in_the_way_first(data, evaluation.held_out_episodes(checkpoints[0], data, lambda text: None), 1, W - 1)[0]
    moved = evaluation.moved_obstacle(data, episode, np.stack([SHIFTS, np.zeros(len(SHIFTS))], axis=1), W)
    runs, graph = zip(*[evaluation.predict_episodes(m, moved, np.arange(len(SHIFTS))) for m in checkpoints])
    graph = graph[0]                                                                 # runs: (S, P, A, 4) each
    truth = moved["states"][:, W:, graph.agents]                                     # (S, P, A, 4)
    truth_moved = _distance(truth, truth[:1]).mean(axis=(1, 2))                       # from the recorded obstacle's
    rows = {f"{shift:g}": {"obstacle_x": float(moved["states"][i, 0, graph.obstacles[0], 0]),
                           "error": mean_std(_distance(p[i], truth[i]).mean() for p in runs),
                           "truth_moved": float(truth_moved[i]),
                           "prediction_moved": mean_std(_distance(p[i], p[0]).mean() for p in runs)}
            for i, shift in enumerate(SHIFTS)}
    panels = [plots.Panel(moved, i, runs[0][i], W, shift_label(shift)) for i, shift in enumerate(SHIFTS)]
    plots.plot_rollouts(panels, out, share=True, label=NAMES["swarmnet"],
                        title=f"Fig. 6: test episode {episode} of the authors' Boids, the obstacle moved right")
    cells = [[shift_label(float(shift)), f"{row['obstacle_x']:.1f}", _cell(row["error"]), f"{row['truth_moved']:.3g}",
              _cell(row["prediction_moved"])] for shift, row in rows.items()]
    lines = ["## Fig. 6: the obstacle moved a little further right each time", "",
             f"![Fig. 6]({os.path.basename(out)})", "",
             f"Test episode {episode} of Table I's file of the authors' Boids, its first {W} states given, predicted "
             f"to its end ({len(truth[0])} steps) by Table I's SwarmNet (Context) (training seed 0 drawn). In each "
             "panel the obstacle is moved right in the given states and in the truth (grey dashed), the authors' "
             "simulator run on from the last given state with the obstacle there; the agents' given states are as "
             "recorded. Below, distances in arena units between two sets of paths, averaged over the predicted steps "
             "and agents; \"moved\" is from the paths with the obstacle as recorded.", ""]
    return {"episode": episode, "shifts": rows}, lines + table_lines(
        "### Where the obstacle is, and what it changes", ["obstacle", "obstacle x", "prediction from the truth",
                                                            "true paths moved", "predicted paths moved"], cells)


def figure8(test_path, demonstrations, models, out):
    """Fig. 8: the model of `demonstrations` on test episodes, every agent and two alone, and how
    often its agents and the truth's go through an obstacle over every episode of the test file."""
    data, checkpoints = ep.load(test_path), _load(models)
    W, episodes = checkpoints[0].config.window, np.arange(len(data["states"]))
    runs = [evaluation.obstacle_passes(m, data, episodes) for m in checkpoints]         # (counts, predictions, graph)
    totals = runs[0][0]["truth"]
    counts = {row: {key: mean_std(counts[row][key] for counts, _, _ in runs) for key in ("agent_steps", "episodes")}
              for row in FIG8_ROWS}
    drawn = in_the_way_first(data, episodes, FIG8_EPISODES, W - 1)
    plots.plot_rollouts([plots.Panel(data, e, runs[0][1][e], W, f"test episode {e}") for e in drawn], out,
                        rows=(None, HIGHLIGHT), label=NAMES["swarmnet"],
                        title=f"Fig. 8: SwarmNet (Context) trained on {demonstrations:,} demonstrations of the "
                              "authors' Boids, on fresh test episodes")
    count = lambda stat: f"{stat['mean']:,.0f}" + (f" ± {stat['std']:,.0f}" if stat["std"] is not None else "")
    cells = [[label, f"{count(counts[row]['agent_steps'])} of {totals['of_agent_steps']:,}",
              f"{count(counts[row]['episodes'])} of {totals['of_episodes']:,}"] for row, label in FIG8_ROWS.items()]
    lines = ["## Fig. 8: a model trained on few demonstrations", "", f"![Fig. 8]({os.path.basename(out)})", "",
             f"The samples experiment's SwarmNet (Context) trained on {demonstrations:,} demonstrations (training "
             f"seed 0 drawn) on test episodes {', '.join(map(str, drawn))} of its fresh test file, from the first "
             f"{W} states to the end; bottom row: agents {', '.join(map(str, HIGHLIGHT))} alone. Below, over all "
             f"{totals['of_episodes']:,} test episodes: the agent-steps inside an obstacle (closer to its centre "
             "than its radius) and the episodes with any, predicted and true over the same steps (the authors' "
             "simulator lets agents into obstacles).", ""]
    return {"demonstrations": demonstrations, "drawn": drawn, **counts, "of_agent_steps": totals["of_agent_steps"],
            "of_episodes": totals["of_episodes"]}, lines + table_lines(
        "### Through the obstacle", ["paths", "agent-steps inside an obstacle", "episodes with one"], cells)


def figure10(chase_path, pairs_path, swarmnets, nris, out):
    """Fig. 10: SwarmNet (Context) given the chase graph and NRI given every pair on the same chaser
    test episodes, from the first window to the end: the mean and last-step position errors."""
    files = {"swarmnet": ep.load(chase_path), "nri": ep.load(pairs_path)}
    models = {"swarmnet": _load(swarmnets), "nri": _load(nris)}
    held_out = {k: evaluation.held_out_episodes(models[k][0], files[k], lambda text: None) for k in files}
    if not (np.array_equal(files["swarmnet"]["states"], files["nri"]["states"])
            and np.array_equal(held_out["swarmnet"], held_out["nri"])):
        raise ExperimentError("Fig. 10: expected the chase-graph file and the all-pairs file to hold the same "
                              "episodes and the two models the same test split")
    episodes, H = held_out["swarmnet"], max(m.config.window for ms in models.values() for m in ms)
    runs = {k: [evaluation.predict_episodes(m, files[k], episodes, H) for m in ms] for k, ms in models.items()}
    agents = runs["nri"][0][1].agents
    runs = {k: [predictions for predictions, _ in r] for k, r in runs.items()}
    truth = np.asarray(files["nri"]["states"])[episodes, H:][:, :, agents]           # (E, P, A, 4)
    rows = {k: {"error": mean_std(_distance(p, truth).mean() for p in r),
                "last_step": mean_std(_distance(p[:, -1], truth[:, -1]).mean() for p in r)} for k, r in runs.items()}
    drawn = [(i, int(e)) for i, e in enumerate(episodes[:FIG10_EPISODES])]
    panels = [plots.Panel(files[k], e, runs[k][0][i], H, f"test episode {e}: {NAMES[k]}")
              for i, e in drawn for k in ("swarmnet", "nri")]
    plots.plot_rollouts(panels, out, rows=(None, HIGHLIGHT),
                        title="Fig. 10: the chaser (the authors' variant), SwarmNet (Context) beside Kipf's NRI")
    cells = [[FIG10_ROWS[k], _cell(row["error"]), _cell(row["last_step"])] for k, row in rows.items()]
    lines = ["## Fig. 10: SwarmNet beside Kipf's NRI on the chaser", "", f"![Fig. 10]({os.path.basename(out)})", "",
             f"Test episodes {', '.join(str(e) for _, e in drawn)} of the authors' chaser, the first {H} states "
             "given and predicted to the end by the chaser experiment's SwarmNet (Context) given each episode's "
             "chase graph and by Table I's NRI (2 edge types) given every pair (training seed 0 drawn); bottom "
             f"row: agents {', '.join(map(str, HIGHLIGHT))} alone. Below, over all {len(episodes)} test episodes: "
             "the mean distance between predicted and true positions, arena units.", ""]
    return {"drawn": [e for _, e in drawn], **rows}, lines + table_lines(
        "### How far the predictions are from the truth", ["model", "mean over the rollout", "at its last step"],
        cells)


def figures_report(plan, results, out_png):
    """Figs. 6, 8 and 10 as OUT/figures-fig6.png, -fig8.png and -fig10.png, each drawn from the first
    seed's models, with their numbers over every seed (the plan names the files `results` holds)."""
    stem, rows = os.path.splitext(out_png)[0], {}
    lines = ["# The paper's pictures of predicted paths: Figs. 6, 8 and 10", ""]
    for name, draw in (("fig6", figure6), ("fig8", figure8), ("fig10", figure10)):
        rows[name], more = draw(*plan[name], f"{stem}-{name}.png")
        lines += more
    return {"rows": rows, "pictures": [f"{stem}-{name}.png" for name in rows]}, lines


EXPERIMENTS = {
    "table1": (table1_steps, table1_report, "Table I: NRI, LSTM, SwarmNet without and with context on Boids, "
                                            "Helbing and Chaser, both data variants, 5 and 40 steps"),
    "table2": (table2_steps, table2_report, "Table II: Kipf's decoder, + context, + Conv1D, + both, SwarmNet "
                                            "(Context), and NRI, on the authors' Boids"),
    "chaser": (chaser_steps, chaser_report, "the chaser's SwarmNet (Context) given each episode's true chase "
                                            "graph, as the paper's was, and given every agent pair, both variants"),
    "like-for-like": (like_steps, like_report, "Table I's SwarmNet (Context) like for like on the authors' variant: "
                                               "Boids, Helbing, the chaser given its chase graph and given every pair; "
                                               "the same on our variant beside it"),
    "helbing": (helbing_steps, helbing_report, "what holds SwarmNet (Context) back on the authors' Helbing: "
                                               "one change to its training at a time, at horizons 1 to 40"),
    "samples": (samples_steps, samples_report, "the training-set-size figure: error against training "
                                               "demonstrations at horizons 1, 5, 10, 20, 40"),
    "sizes": (sizes_steps, sizes_report, "one model for any swarm size: trained on 5 agents or a mix, on 3 to 40 "
                                         "agents, before and after fine-tuning the node decoder and read-out"),
    "figures": (figures_steps, figures_report, "the paper's Figs. 6, 8 and 10: the obstacle moved, a model of 1,000 "
                                               "demonstrations (and how often it goes through the obstacle), "
                                               "SwarmNet beside NRI on the chaser"),
}
PICTURED = ("samples", "sizes", "figures")          # the reports that draw: given OUT/NAME.png


def experiment_steps(name, scale_name="small", seeds=1, out="results", jobs=1):
    """The checked arguments' (scale, work folder, steps, plan) of experiment `name`; the folder is made."""
    for what, value, known in (("experiment", name, EXPERIMENTS), ("--scale", scale_name, SCALES)):
        if value not in known:
            raise ValueError(f"{what} {value!r}: expected one of {', '.join(known)}")
    for flag, value, what in (("--seeds", seeds, "training seeds"), ("--jobs", jobs, "worker processes")):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{flag} {value!r}: expected a whole number of {what} >= 1")
    scale = SCALES[scale_name]
    work = os.path.join(out, "work", scale_name)
    os.makedirs(work, exist_ok=True)
    sims.check_output(os.path.join(out, f"{name}.json"), (".json",))
    return (scale, work) + EXPERIMENTS[name][0](work, scale, seeds)


PLAN_PREAMBLE = "import bench, experiments; bench.reuse_freed_memory(); "     # as the command line does


def plan_commands(name, scale_name="small", seeds=1, out="results"):
    """Every step of experiment `name` not made yet as one shell command a line, in stages (a
    `# stage k` line before each): the commands of a stage may all run at once, on any machines
    that share this folder, and a stage waits for the one before; `experiments.py NAME` then only
    collects what they made."""
    _, _, steps, plan = experiment_steps(name, scale_name, seeds, out)
    lines, here = [], shlex.quote(os.getcwd())
    for k, wave in enumerate(waves([s for s in needed(steps, plan) if not _made(s)]), 1):
        lines.append(f"# stage {k}")
        lines += [f"cd {here} && python -c {_shell_quoted(PLAN_PREAMBLE + s.command)}" for s in wave]
    return lines or [f"# nothing to run: every step is made; `python experiments.py {name}` collects them"]


def _shell_quoted(text):
    """`text` as one shell word: in double quotes when nothing in it is special there (a call's
    repr uses single quotes), else shlex.quote's."""
    return f'"{text}"' if not set(text) & set('"$`\\!') else shlex.quote(text)


def run(name, scale_name="small", seeds=1, out="results", log=print, jobs=1):
    """Run experiment `name`, going on from what a stopped run left; writes and returns OUT/NAME.json."""
    scale, work, steps, plan = experiment_steps(name, scale_name, seeds, out, jobs)
    report, what = EXPERIMENTS[name][1:]
    log(f"{name} at scale {scale_name} ({scale.about}), {seeds} training seed(s): {len(steps)} steps; "
        f"files in {work}" + (f"; {jobs} worker processes" if jobs > 1 else ""))
    started = time.perf_counter()
    results = run_steps(name, needed(steps, plan), log, jobs)
    extra = (os.path.join(out, f"{name}.png"),) if name in PICTURED else ()
    numbers, lines = report(plan, results, *extra)
    trained, seconds = {}, {}                                      # each kind of model, as trained
    for step in (s for s in steps if s.kind == "train"):
        made = training_record(step.out, step.args.get("arch", "swarmnet"), step.args.get("init"))
        seconds[os.path.basename(step.out)] = made["seconds"]
        trained.setdefault(made["kind"], made["model"])
    record = {"experiment": name, "what": what, "scale": scale_name, "scale_settings": dataclasses.asdict(scale),
              "seeds": list(range(seeds)), "data_seed": 0, "split_seed": 0,
              "default_config": dataclasses.asdict(sn.CONFIGS["default"]), "models": trained,
              **numbers, "commands": [s.command for s in steps], "training_seconds": seconds,
              "wall_seconds_this_run": round(time.perf_counter() - started, 1), "jobs": jobs, "environment": environment(),
              "written": time.strftime("%Y-%m-%d %H:%M:%S")}
    _write_json(os.path.join(out, f"{name}.json"), record)
    commands = ["", "## How this was made", "",
                f"`python experiments.py {name} --scale {scale_name} --seeds {seeds} --out {out}"
                + (f" --jobs {jobs}" if jobs > 1 else "") + "` ran these steps "
                f"(training seeds {', '.join(map(str, range(seeds)))}; data seed 0, split seed 0). Its "
                f"{len(seconds)} trainings took {sn.clock(sum(seconds.values()))} in all, as their checkpoints "
                f"measured them (on {record['environment']['cpus']} CPUs, shared with whatever else ran; "
                f"the JSON has each); this run took {sn.clock(record['wall_seconds_this_run'])}"
                + (f" with {jobs} worker processes" if jobs > 1 else "") + ", reading back "
                "what the runs before it had made. Cells are the mean ± sample standard deviation over the seeds.",
                "", "```", *[s.command for s in steps if s.kind in ("data", "train")], "```", ""]
    with open(os.path.join(out, f"{name}.md"), "w") as f:
        f.write("\n".join(lines + commands))
    log(f"wrote {os.path.join(out, name + '.json')} and {os.path.join(out, name + '.md')}")
    return record


# ---- 6. Expected time ---------------------------------------------------------------------------

def measured_rates(out):
    """{arch: window-steps per second} of the small-scale trainings recorded in OUT/*.json (or {})."""
    totals, seen = {}, set()                                       # a training two experiments share counts once
    for name, (make_steps, _, _) in EXPERIMENTS.items():
        path = os.path.join(out, f"{name}.json")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            record = json.load(f)
        if record.get("scale") != "small":
            continue
        steps, _ = make_steps(os.path.join(out, "work", "small"), SCALES["small"], len(record["seeds"]))
        by_file = {os.path.basename(s.out): s for s in steps if s.kind == "train"}
        for file, seconds in record["training_seconds"].items():
            step = by_file.get(file)
            if step is not None and seconds > 0 and file not in seen:
                seen.add(file)
                arch = step.args.get("arch", "swarmnet")                   # a fine-tuning: SwarmNet's rate
                work, spent = totals.get(arch, (0.0, 0.0))
                totals[arch] = (work + step.work, spent + seconds)
    return {arch: work / spent for arch, (work, spent) in totals.items()}


def expected_seconds(steps, rates):
    """The training time of `steps` at `rates` (an unmeasured kind: the slowest), or None without any."""
    if not rates:
        return None
    slowest = min(rates.values())
    return sum(step.work / rates.get(step.args.get("arch", "swarmnet"), slowest) for step in steps
               if step.kind == "train")


# ---- 7. Command line ----------------------------------------------------------------------------

def main(argv=None):
    parser = argparse.ArgumentParser(prog="experiments.py", description=__doc__.split("\n")[0],
                                     epilog="`python experiments.py list` says what each experiment runs.")
    parser.add_argument("name", choices=list(EXPERIMENTS) + ["list"], help="the experiment to run, or list")
    parser.add_argument("--scale", choices=list(SCALES), default="small",
                        help="tiny (tests), small (this machine; the default), hour (20 times small's data) or paper "
                             "(the paper's data sizes)")
    parser.add_argument("--seeds", type=int, default=1, help="training seeds 0 .. N-1 (default 1); more "
                                                             "seeds later add only the missing trainings")
    parser.add_argument("--out", default="results", help="folder of NAME.json, NAME.md and work/ (default results)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes of one BLAS thread each (default 1); "
                                                           "their output goes to a .log beside each file")
    parser.add_argument("--plan", action="store_true",
                        help="print the steps not made yet as shell commands in stages, for a scheduler of your own "
                             "(docs/experiments.md); rerunning without --plan then collects")
    args = parser.parse_args(argv)
    if hasattr(sys.stdout, "reconfigure"):
        sys.stdout.reconfigure(line_buffering=True)                # progress shows at once in a log file too
    if args.name == "list":
        rates = measured_rates(args.out)
        for name, (make_steps, _, what) in EXPERIMENTS.items():
            print(f"{name}: {what}")
            for scale_name, scale in SCALES.items():
                steps, _ = make_steps(os.path.join(args.out, "work", scale_name), scale, args.seeds)
                trainings = sum(s.kind == "train" for s in steps)
                seconds = expected_seconds(steps, rates)
                hours = lambda t: f"{t / 3600:,.1f} h" if t >= 3600 else f"{t / 60:,.0f} min"
                expected = "" if seconds is None else \
                    f"; about {hours(seconds)} of training here ({hours(seconds / 2)} with --jobs 2)"
                print(f"  --scale {scale_name:5s}  {trainings:3d} trainings, {sum(s.work for s in steps):14,.0f} "
                      f"window-steps{expected}; {scale.about}")
        if rates:
            print("expected hours: at the rates (window-steps per second) of the small-scale trainings recorded in "
                  f"{args.out}/*.json: " + ", ".join(f"{arch} {rate:,.0f}" for arch, rate in sorted(rates.items()))
                  + "; some ran beside other work, which made them up to 2.8 times slower than on an idle machine")
        return 0
    bench.reuse_freed_memory()                                     # a training's temporaries: no faults each step
    try:                                                           # run checks --seeds and --jobs before any work
        if args.plan:
            print("\n".join(plan_commands(args.name, args.scale, args.seeds, args.out)))
        else:
            run(args.name, args.scale, args.seeds, args.out, jobs=args.jobs)
    except (ValueError, OSError, ExperimentError, sn.TrainingError) as err:
        print(f"experiments.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
