"""cli.py: the command line of swarmnet.py (`python swarmnet.py --help`), and the demo.

Each subcommand is a short function that reads its flags and calls the modules' functions;
baselines.py builds its own command line on `command_line` and `run`.
"""
import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

import bench
import episodes as ep
import evaluation
import plots
import sampling
import sims
import swarmnet as sn


def demo(seed=0, folder="runs/demo", episodes=800, max_minutes=None, log=print):
    """Make a small Boids data set, train CONFIGS["demo"], print the table, draw a rollout.

    A fixed amount of work (seeded data and training, one epoch at each of the horizons 1, 3, 5
    and 10), so that one machine prints the same table whatever its load; `max_minutes` is a
    budget for those who want one (a budget makes the result depend on the machine's speed).
    """
    os.makedirs(folder, exist_ok=True)
    started = time.perf_counter()
    log(f"1/4 simulating {episodes} Boids episodes (5 agents, a goal, an obstacle), seed {seed}")
    data = sims.simulate("boids", episodes, agents=5, obstacles=1, seed=seed)
    ep.save(os.path.join(folder, "boids.npz"), data)
    data = ep.validate(data)
    budget = "" if max_minutes is None else f", for at most {max_minutes} minutes"
    log(f"2/4 training the demo configuration (the default's mechanisms in narrower layers; one epoch a stage{budget})")
    model = sn.train(data, sn.CONFIGS["demo"], seed=seed, out=os.path.join(folder, "model.npz"), max_minutes=max_minutes,
                  log=log)
    test = np.array(model.info["split"]["test"])
    log("3/4 evaluating on the held-out test episodes")
    table = evaluation.evaluate(model, data, test, (5, 40))
    log(evaluation.format_table(table, evaluation.PAPER_BOIDS, "paper (their data)"))
    log("the paper's figures are the authors' convention on the authors' Boids; these episodes are our "
        "variant's, so they compare only roughly (README, 'Two metrics')")
    picture = os.path.join(folder, "demo.png")
    W = model.config.window
    episode = next((int(e) for e in test if evaluation.obstacle_in_the_way(data, e, W - 1)), int(test[0]))
    predictions, graph = evaluation.predict_episode(model, data, episode)
    plots.plot_prediction(data, episode, predictions, W, picture,
                          f"Boids test episode {episode}: SwarmNet's {len(predictions)}-step rollout")
    way = evaluation.route(data, episode, graph.agents, predictions)
    log(f"4/4 wrote {picture}: test episode {episode}, the first whose obstacle stands between the flock and the "
        f"goal; at the last step the predicted agents are {way['goal'][0]:.1f} from the goal on average (the true "
        f"ones {way['goal'][1]:.1f}); {way['inside'][0]:.0%} of the predicted agent-steps are inside the obstacle "
        f"(the true ones {way['inside'][1]:.0%}), {-way['clearance'][0]:.1f} deep at most")
    beaten = all(row[c]["swarmnet"] < min(row[c]["copy_last"], row[c]["constant_velocity"])
                 for row in table["horizons"].values() for c in ("ours", "authors"))
    result = {**table, "picture": {"episode": episode, **way}, "seed": seed, "episodes_simulated": episodes}
    with open(os.path.join(folder, "demo.json"), "w") as f:
        json.dump(result, f, indent=1)
    log(f"SwarmNet {'beats' if beaten else 'does NOT beat'} both baselines at 5 and 40 steps in both conventions; "
        f"{sn.clock(time.perf_counter() - started)} in all. Files (the table in demo.json) are in {folder}/.")
    return result


# The Config fields that train's flags of the same name set (--weight-decay sets weight_decay).
CONFIG_FLAGS = ("dropout", "aggregation", "readout", "weight_decay", "input_noise", "clip_norm", "centre",
                "geometry", "conv", "edge", "node", "trainable")


def _configure(config, args):
    """The named configuration with the command line's changes, checked by Config.check (whose
    message then names the flag)."""
    changes = {name: tuple(value) if isinstance(value, list) else value
               for name in CONFIG_FLAGS if (value := getattr(args, name)) is not None}
    try:
        config = config.with_curriculum(args.horizons, args.epochs, args.batch, args.lr)
        return dataclasses.replace(config, **changes).check()
    except sn.ConfigError as err:
        given = getattr(args, err.field, None)
        if given is None:                                          # not from a flag: the named config's own
            raise
        shown = " ".join(map(str, given)) if isinstance(given, list) else given
        raise ValueError(f"--{err.field.replace('_', '-')} {shown}: expected {err.expected}") from None


at_least = lambda low: lambda v: v is None or (np.isfinite(v) and v >= low)
above = lambda low: lambda v: v is None or (np.isfinite(v) and v > low)
# Every value a command reads that no run can use: (command, flag, holds, expected); a list's
# smallest value is checked. The Config fields' flags are checked by Config.check (_configure).
FLAG_RULES = ((None, "--seed", at_least(0), "a whole number >= 0"),
              (None, "--split-seed", at_least(0), "a whole number >= 0"),
              ("train", "--epoch-scale", above(0), "a finite number > 0"),
              ("train", "--max-minutes", lambda v: v is None or v > 0, "a number of minutes > 0"),
              ("eval", "--steps", at_least(1), "horizons >= 1"),
              ("eval", "--sizes", at_least(2), "numbers of agents >= 2"),
              ("eval", "--size-episodes", at_least(1), "a whole number >= 1"),
              ("eval", "--size-seed", at_least(0), "a whole number >= 0"),
              ("sample", "--samples", at_least(1), "a whole number >= 1"),
              ("sample", "--steps", at_least(1), "a whole number >= 1"),
              ("sample", "--input-noise", at_least(0), "a standard deviation >= 0"),
              ("sample", "--continuations", at_least(0), "a whole number >= 0"),
              ("calibrate", "--windows", at_least(1), "a whole number >= 1"),
              ("calibrate", "--samples", at_least(2), "a whole number >= 2"),
              ("calibrate", "--steps", at_least(1), "a whole number >= 1"),
              ("calibrate", "--input-noise", at_least(0), "a standard deviation >= 0"),
              ("bench", "--batch", at_least(1), "a whole number >= 1"),
              ("bench", "--seconds", above(0), "a finite number > 0"),
              ("bench", "--threads", at_least(1), "a whole number >= 1"))


def _check_flags(args):
    """Refuse, before any work, flags whose values no run can use; each message names its flag."""
    if args.demo and args.demo_minutes is not None and not args.demo_minutes > 0:
        raise ValueError(f"--max-minutes {args.demo_minutes}: expected a number of minutes > 0")
    for command, flag, holds, expected in FLAG_RULES:
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if command in (None, args.command) and not holds(min(value) if isinstance(value, list) else value):
            raise ValueError(f"{flag} {value}: expected {expected}")


def _train_flags(sub):
    """The flags of `train`."""
    p = sub.add_parser("train", help="train on an episode file")
    p.add_argument("--data", required=True, nargs="+",
                   help="episode file(s) (.npz, the format of sims.py); several, e.g. of different swarm sizes, "
                        "are trained on together")
    p.add_argument("--out", required=True, help="checkpoint to write (.npz); the best model so far is kept there")
    p.add_argument("--resume", action="store_true",
                   help="go on with the interrupted training whose checkpoint is --out, with its own settings, "
                        "to the same weights as a run that never stopped")
    p.add_argument("--config", choices=sorted(sn.CONFIGS), default=None,
                   help="default (small, minutes), plus (the default with dropout 0.2, for SwarmNet+'s "
                        "sampling), demo (24k weights, --demo's) or paper (the authors' sizes, 559k weights)")
    p.add_argument("--seed", type=int, default=None, help="seed of the weights, the shuffling and dropout (default 0)")
    p.add_argument("--split-seed", type=int, default=None,
                   help="seed of the train/validation/test split (default 0: fixed, so that trainings with "
                        "other --seed are measured on the same test episodes)")
    p.add_argument("--epoch-scale", type=float, default=None,
                   help="multiply every curriculum stage's epochs by this (default 1)")
    p.add_argument("--max-minutes", type=float, default=None,
                   help="wall-clock budget; training then ends cleanly with its best checkpoint (default none)")
    p.add_argument("--dropout", type=float, default=None, help="dropout probability (SwarmNet+; default: the config's)")
    p.add_argument("--aggregation", choices=sn.AGGREGATIONS, default=None,
                   help="gather each edge type's messages by their sum (the paper's), mean, or attention "
                        "(a learned softmax over each agent's edges; default: the config's)")
    p.add_argument("--readout", choices=sn.READOUTS, default=None,
                   help="change: the decoder gives the change of all four components (the paper's); kinematic: "
                        "of the velocity, and the position moves by dt x the new velocity plus a learned "
                        "correction (default: the config's; kinematic in default, change in paper)")
    p.add_argument("--input-noise", type=float, default=None,
                   help="training only: Gaussian noise on the input windows, its std in units of each "
                        "component's typical one-step change (default: the config's; 0.3 in default, 0 in paper)")
    p.add_argument("--centre", action="store_true", default=None,
                   help="see positions about the mean node position of each window's last state, so that the "
                        "model cannot depend on where in the arena the swarm is (default: the config's, off)")
    p.add_argument("--geometry", action="store_true", default=None,
                   help="give each edge's MLP the products of its offset with itself and with the velocities "
                        "(r.r, r.v, r x v, r.u, r x u), which ReLUs cannot form (default: the config's, off)")
    p.add_argument("--clip-norm", type=float, default=None,
                   help="training only: clip the gradient's L2 norm to this before each Adam step "
                        "(default: the config's, 0 = off)")
    p.add_argument("--horizons", type=int, nargs="+", help="curriculum horizons, e.g. 1 3 5 10 (default: the config's)")
    p.add_argument("--epochs", type=int, nargs="+", help="epochs of each stage, e.g. 10 5 3 3 (default: the config's)")
    p.add_argument("--batch", type=int, nargs="+", help="batch size: one for all stages, or one per stage")
    p.add_argument("--lr", type=float, nargs="+", help="Adam learning rate: one for all stages, or one per stage")
    p.add_argument("--weight-decay", type=float, help="L2 penalty on the MLPs' hidden weights (default: the config's)")
    p.add_argument("--conv", type=int, nargs="+", help="Conv1D filters per layer, e.g. 32 64 128 (default: the config's)")
    p.add_argument("--edge", type=int, nargs="+", help="hidden widths of each edge MLP, e.g. 128 128 128")
    p.add_argument("--node", type=int, nargs="+", help="hidden widths of the node decoder, e.g. 128 128")
    p.add_argument("--init", help="fine-tune this checkpoint: start from its weights and scales, with its "
                                  "configuration (the flags above still apply on top)")
    p.add_argument("--trainable", nargs="+", help="train only these weight groups (conv, edge, node, out), e.g. "
                                                  "node out, the authors' transfer to other swarm sizes "
                                                  "(default: every weight)")
    return p


def _eval_flags(sub):
    """The flags of `eval` and `predict`."""
    p = sub.add_parser("eval", help="normalised MSE against the baselines, in our and the authors' conventions")
    p.add_argument("--model", required=True, nargs="+",
                   help="checkpoint (.npz); several (e.g. one per training seed) give the mean ± standard deviation, "
                        "or with --sizes a table and a line each, on the same fresh episodes")
    p.add_argument("--data", help="episode file; its test split if it is the training file, else all its "
                                  "episodes (not needed with --sizes)")
    p.add_argument("--steps", type=int, nargs="+", default=[5, 40], help="horizons (default 5 40)")
    p.add_argument("--sizes", type=int, nargs="+",
                   help="instead of --data: fresh episodes of each of these numbers of agents, made like the "
                        "model's training data; prints the table and draws error against swarm size")
    p.add_argument("--size-episodes", type=int, default=100, help="episodes per size with --sizes (default 100)")
    p.add_argument("--size-seed", type=int, default=11, help="simulator seed of those episodes (default 11)")
    p.add_argument("--plot", help="picture to write with --sizes (default: beside the model, <model>_sizes.png)")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="on the model's training file: its test episodes, or its validation ones to choose "
                        "settings on (default test)")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument("--breakdown", action="store_true",
                   help="also show where the longest horizon's error comes from: by step, by state component, "
                        "worst windows, closeness to obstacles, how hard the truth turns, how fast the agents go")
    p = sub.add_parser("predict", help="draw a rollout of one episode against the truth")
    p.add_argument("--model", required=True, help="checkpoint (.npz)")
    p.add_argument("--data", required=True, help="episode file (.npz)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--out", required=True, help="picture to write (.png)")


def _sampling_flags(sub):
    """The flags of `sample`, `calibrate` and `bench`."""
    p = sub.add_parser("sample", help="SwarmNet+: many stochastic futures of one episode's window, drawn; the "
                                      "samples are saved beside the picture as .npz")
    p.add_argument("--model", required=True, help="checkpoint (.npz), trained with --dropout for MC dropout")
    p.add_argument("--data", required=True, help="episode file (.npz)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--start", type=int, default=0, help="first step of the input window (default 0)")
    p.add_argument("--samples", type=int, default=100, help="futures to sample (default 100)")
    p.add_argument("--steps", type=int, default=40, help="steps of each future (default 40)")
    p.add_argument("--input-noise", type=float, default=0.0,
                   help="N(0, s^2) on what the model sees at every step, arena units (default 0; the paper: 1)")
    p.add_argument("--no-dropout", action="store_true", help="dropout off: input noise is the only randomness")
    p.add_argument("--highlight", type=int, nargs=2, default=[0, 1], help="the two agents drawn in colour "
                                                                          "(default 0 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the dropout masks and the noise (default 0)")
    p.add_argument("--continuations", type=int, default=0,
                   help="also run the file's own simulator this many times from the window's last state and draw "
                        "its distribution at step 30 over the samples' (default 0: none)")
    p.add_argument("--out", required=True, help="picture to write (.png); FILE.npz gets the samples")
    p = sub.add_parser("calibrate", help="SwarmNet+: how well its sampled futures match the simulator's own "
                                         "noisy continuations, for four samplers")
    p.add_argument("--model", required=True, help="checkpoint (.npz), trained with --dropout")
    p.add_argument("--data", required=True, help="episode file made by sims.py (its meta says the simulator "
                                                 "and its noise); its test split if the model was trained on it")
    p.add_argument("--windows", type=int, default=50, help="random held-out windows (default 50)")
    p.add_argument("--samples", type=int, default=100, help="futures per sampler and window, and as many "
                                                            "continuations (default 100)")
    p.add_argument("--steps", type=int, default=40, help="steps of each future (default 40)")
    p.add_argument("--input-noise", type=float, default=1.0, help="the noisy samplers' input noise, arena "
                                                                  "units (default 1, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the windows, masks and noise (default 0)")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="on the model's training file: its test episodes, or its validation ones to choose "
                        "settings such as the dropout rate on (default test)")
    p.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    p = sub.add_parser("bench", help="training speed against this machine's matrix multiply")
    p.add_argument("--batch", type=int, default=256, help="windows per training batch (default 256)")
    p.add_argument("--seconds", type=float, default=2.0, help="seconds to time each case (default 2)")
    p.add_argument("--threads", type=int, default=None, help="BLAS threads (default: all; 1 is what every "
                                                               "training of experiments.py --jobs 2 gets)")


def command_line(prog="swarmnet.py"):
    """The parser of every command: (parser, its subcommands, the train command's parser). Another
    program (baselines.py) adds its own flags and commands to them; --resume learns from the train
    parser which flags it refuses."""
    parser = argparse.ArgumentParser(prog=prog,
        description="SwarmNet from scratch: train, evaluate and run a graph network that predicts swarms.",
        epilog="Start with: python swarmnet.py --demo")
    parser.add_argument("--demo", action="store_true",
                        help="simulate a small Boids data set, train, print the table, write runs/demo/demo.png")
    parser.add_argument("--seed", type=int, default=0, help="random seed for --demo (default 0)")
    parser.add_argument("--max-minutes", type=float, default=None, dest="demo_minutes",
                        help="--demo: stop training after this many minutes (default: none; the demo is a fixed "
                             "amount of work, the same table on every run)")
    sub = parser.add_subparsers(dest="command")
    train_parser = _train_flags(sub)
    _eval_flags(sub)
    _sampling_flags(sub)
    return parser, sub, train_parser


# The train flags that --resume takes; every other one it refuses, since the checkpoint has its own.
RESUME_TAKES = ("data", "out", "resume", "max_minutes")


def train_command(args, train_parser, configs, kinds, log):
    for path in args.data:
        if os.path.exists(path) and os.path.exists(args.out) and os.path.samefile(path, args.out):
            raise ValueError(f"--out {args.out} is the --data file {path}: the checkpoint would overwrite "
                             f"the data set; expected another file name")
    sims.check_output(args.out, (".npz",))
    if args.resume:
        defaults = vars(train_parser.parse_args(["--data", "d", "--out", "o"]))
        given = [flag for flag, value in vars(args).items()
                 if flag in defaults and flag not in RESUME_TAKES and value != defaults[flag]]
        if given:
            raise ValueError(f"--resume goes on with the checkpoint's own settings; drop --{given[0].replace('_', '-')}")
        if not os.path.exists(args.out):
            raise ValueError(f"--resume: '{args.out}' does not exist, so there is nothing to resume")
        model = sn.resume(args.out, [ep.load(path) for path in args.data], args.max_minutes, log, kinds)
    else:
        init = None
        if args.init:
            if args.config:
                raise ValueError("--init fine-tunes the checkpoint's own configuration; drop --config")
            init = sn.load_checkpoint(args.init, kinds)
            log(f"fine-tuning {args.init}" + (f": only {', '.join(args.trainable)} train" if args.trainable else ""))
        config = _configure(init.config if init else configs[args.config or "default"], args)
        data = [ep.load(path) for path in args.data]
        model = sn.train(data, config, args.seed or 0, args.out, args.epoch_scale or 1.0, args.max_minutes,
                      log, split_seed=args.split_seed or 0, init=init)
    curve = os.path.splitext(args.out)[0] + "_history.png"
    plots.plot_history(model.info["history"], curve)
    log(f"wrote {args.out} (best validation score {min(r['val'] for r in model.info['history']):.4f}) "
        f"and its learning curve {curve}")


def eval_sizes_command(args, kinds, log):
    if args.data or args.breakdown or args.split != "test":
        raise ValueError("--sizes: give no --data, --breakdown or --split (it makes its own data)")
    plot = args.plot or os.path.splitext(args.model[0])[0] + "_sizes.png"
    sims.check_output(plot, (".png",), "--plot")
    models = [sn.load_checkpoint(path, kinds) for path in args.model]
    tables = evaluation.evaluate_sizes(models, args.sizes, tuple(args.steps), args.size_episodes, args.size_seed,
                            (lambda t: None) if args.json else log)
    plots.plot_sizes(tables, args.model, plot, f"{args.size_episodes} fresh episodes per size (seed {args.size_seed})")
    if args.json:
        print(json.dumps({"sizes": tables[0], "plot": plot} if len(models) == 1 else
                         {"models": dict(zip(args.model, tables)), "plot": plot}))
    else:
        for path, table in zip(args.model, tables):
            print((f"{path}\n" if len(models) > 1 else "") + evaluation.format_sizes(table))
        log(f"wrote {plot}")


def eval_command(args, kinds, log):
    if args.sizes:
        return eval_sizes_command(args, kinds, log)
    if not args.data:
        raise ValueError("eval: give --data (an episode file) or --sizes")
    models, data = [sn.load_checkpoint(path, kinds) for path in args.model], ep.load(args.data)
    quiet = (lambda t: None) if args.json else log
    chosen = [evaluation.held_out_episodes(model, data, quiet if i == 0 else (lambda t: None), args.split)
              for i, model in enumerate(models)]
    if any(not np.array_equal(chosen[0], c) for c in chosen[1:]):
        raise ValueError(f"--model: these checkpoints hold different {args.split} episodes of this file (other "
                         "split seeds); a mean over them would mix episodes. Train them with one --split-seed")
    tables = [evaluation.evaluate(model, data, chosen[0], tuple(args.steps)) for model in models]
    table = evaluation.combine_tables(tables) if len(tables) > 1 else tables[0]
    if len(tables) > 1:
        table["per_model"] = dict(zip(args.model, tables))
    if args.breakdown:
        table["breakdown"] = evaluation.error_breakdown(models[0], data, chosen[0], max(args.steps))
    paper = evaluation.paper_reference(data)
    labels = sorted({model.config.LABEL for model in models})
    print(json.dumps({**table, "paper": paper}) if args.json else
          evaluation.format_table(table, paper, model_label=" / ".join(labels)))
    if not args.json and paper is None:
        print("(the paper's Table I is in the authors' convention on data of the authors' variant: "
              "compare with a file made by `sims.py ... --variant authors`)")
    if args.breakdown and not args.json:
        print(evaluation.format_breakdown(table["breakdown"]))


def predict_command(args, kinds, log):
    sims.check_output(args.out, (".png",))
    model, data = sn.load_checkpoint(args.model, kinds), ep.load(args.data)
    E = len(data["states"])
    if not 0 <= args.episode < E:
        raise ValueError(f"--episode {args.episode}: expected 0 to {E - 1}")
    which = sn.trained_on(model, data)
    if which is not None and args.episode in sn.training_files(model.info)[which]["split"]["train"]:
        log(f"note: episode {args.episode} is one the model was trained on")
    predictions, _ = evaluation.predict_episode(model, data, args.episode)
    plots.plot_prediction(data, args.episode, predictions, model.config.window, args.out)
    log(f"wrote {args.out}")


def sample_command(args, kinds, log):
    sims.check_output(args.out, (".png",))
    model, data = sn.load_checkpoint(args.model, kinds), ep.load(args.data)
    if model.config.dropout == 0 and args.input_noise == 0:
        log("note: the model has no dropout and there is no --input-noise: every sample is the same rollout")
    elif model.config.dropout == 0 and not args.no_dropout:
        log("note: the model was trained without dropout, so input noise is the only randomness")
    futures, truth, graph = sampling.sample_episode(model, data, args.episode, args.start, args.steps, args.samples,
                                           np.random.default_rng(args.seed), args.input_noise, not args.no_dropout)
    A = len(graph.agents)
    if not all(0 <= a < A for a in args.highlight) or args.highlight[0] == args.highlight[1]:
        raise ValueError(f"--highlight {' '.join(map(str, args.highlight))}: expected two different "
                         f"agents, 0 to {A - 1}")
    arrays = os.path.splitext(args.out)[0] + ".npz"
    saved = {"samples": futures, "truth": truth, "episode": np.int64(args.episode),
             "start": np.int64(args.start), "input_noise": np.float64(args.input_noise),
             "dropout": np.float64(model.config.dropout if not args.no_dropout else 0.0), "seed": np.int64(args.seed)}
    reference = None
    if args.continuations:
        last = args.start + model.config.window - 1
        reference = sims.continuations(data, args.episode, last, args.steps, args.continuations,
                                       seed=args.seed + 1)[:, :, graph.agents]
        saved["continuations"] = reference
    ep.write_npz(arrays, saved)
    plots.plot_samples(data, args.episode, args.start, model.config.window, futures, truth, graph, args.out,
                 tuple(args.highlight), reference=reference)
    log(f"wrote {args.out} and {arrays} (samples {futures.shape}: samples, steps, agents, state)")


def calibrate_command(args, kinds, log):
    model, data = sn.load_checkpoint(args.model, kinds), ep.load(args.data)
    if not (data.get("meta") or {}).get("noise"):
        log("note: the file's simulator has no noise (sims.py --perception-noise / --motor-noise): its "
            "continuations are all one future")
    quiet = (lambda t: None) if args.json else log
    episodes = evaluation.held_out_episodes(model, data, quiet, args.split)
    scores = sampling.calibration(model, data, episodes, args.windows, args.samples, args.steps, args.input_noise,
                         args.seed, log=quiet)
    if args.json:
        print(json.dumps({name: {k: np.asarray(v).tolist() for k, v in sc.items()} for name, sc in scores.items()}))
    else:
        print(sampling.format_calibration(scores))


def main(argv=None):
    """The command line of swarmnet.py: exit code 0, 1 (training diverged) or 2 (bad input)."""
    parser, _, train_parser = command_line()
    args = parser.parse_args(argv)
    if not args.demo and args.command is None:
        parser.error("nothing to do: give --demo or one of train, eval, predict, bench")
    return run(args, train_parser)


def run(args, train_parser, configs=sn.CONFIGS, kinds=None, prog="swarmnet.py"):
    """Carry out parsed command-line `args` (command_line's): the exit code. `configs` are what
    --config names (baselines.py gives those of its --arch), `kinds` the model kinds checkpoints
    may hold (load_checkpoint), `prog` the program's name in its messages."""
    log = lambda text: print(text, flush=True)
    reused = bench.reuse_freed_memory()
    try:
        _check_flags(args)
        if args.demo:
            demo(args.seed, max_minutes=args.demo_minutes, log=log)
        elif args.command == "train":
            train_command(args, train_parser, configs, kinds, log)
        elif args.command == "bench":
            log("malloc: freed memory is kept for reuse (glibc)" if reused else
                "malloc: the system's defaults (not glibc, so reuse_freed_memory() does nothing)")
            bench.bench(args.batch, args.seconds, args.threads, log)
        else:
            {"eval": eval_command, "predict": predict_command, "sample": sample_command,
             "calibrate": calibrate_command}[args.command](args, kinds, log)
    except sn.TrainingError as err:
        print(f"{prog}: training stopped: {err}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
