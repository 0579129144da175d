"""Bad and hostile inputs to sims.py and swarmnet.py, each with the answer it must get.

One parametrised table per class of input, with readable ids:

1. unreadable files (empty, a truncated zip, random bytes, text, a pickle, an .npy header that
   declares terabytes) given to every reader of episode files and checkpoints: exit code 2 and
   "not a readable .npz file" with the user's path, never a traceback, never advice to allow
   pickles, and never an allocation of what a header claims;
2. output paths that cannot be written (an existing folder, a folder that refuses writes, the
   training data itself): refused before any work, naming the user's --out;
3. temporary files: named after the writer's process, and the left-overs of dead writers cleared;
4. the permissions of written files: what a new file gets under the umask, not mkstemp's 0o600;
5. values that pass a shallow check but break later (a complex dt, states beyond float32, zero or
   NaN scales, a negative width in a checkpoint's configuration): refused when read, naming the key;
6. divergence: a NaN validation score stops training with TrainingError (exit code 1);
7. flags of swarmnet.py that are out of range: exit 2 naming the flag, nothing left behind;
8. simulator extremes (terabytes of states, dt = 1e300, billions of sub-steps, 200 bodies);
9. which file is the training file: another file with the same states but another graph is not;
10. what already works: malformed arrays keep their clear messages through every command;
11. a `meta` of the wrong form (params a list, a simulator that is not a name, an unknown parameter):
    every reader of meta (show, stats, eval, predict, sample, calibrate, eval --sizes, robots) works
    with the defaults or refuses naming meta.

Every command runs in-process (`sims.main`, `cli.main`) under a deadline, so that a check made
after the work fails the test instead of hanging it. The inputs are tiny (12 episodes of 3 agents,
a model of a few hundred weights), made once per module.
"""
import builtins
import contextlib
import dataclasses
import errno
import io
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
import tracemalloc
import types
import zipfile

import numpy as np
import pytest

import cli
import episodes as ep
import evaluation
import sims
import swarmnet as sn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOO_MANY = 10**8           # episodes: an argument check that ran after the work would never return
UNREADABLE = "not a readable .npz file"
TINY = sn.Config(conv=(4, 4, 4), edge=(8, 8), node=(8,), horizons=(1,), epochs=(1,), batch=(64,), lr=(1e-3,))
# The same sizes and curriculum on the command line, so that a check made too late costs little.
TINY_FLAGS = ["--conv", "4", "4", "4", "--edge", "8", "8", "--node", "8", "--horizons", "1",
              "--epochs", "1", "--batch", "64"]
DEAD_PID = 999999999       # above Linux's largest pid (2**22): no process has it


# ---- helpers ------------------------------------------------------------------------------------

class TookTooLong(Exception):
    """A command did not finish within its deadline: its check came after the work, or it hung."""


@contextlib.contextmanager
def deadline(seconds):
    """Raise TookTooLong in the block after `seconds` of wall-clock time (where SIGALRM exists)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def expire(signum, frame):
        raise TookTooLong(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run(main, argv, capsys, seconds=20):
    """main(argv) -> (exit code, stdout, stderr); argparse's SystemExit counts as its exit code."""
    try:
        with deadline(seconds):
            code = main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def fill(template, **paths):
    """The argument list `template` with its {name} placeholders replaced by paths."""
    return [a.format(**{k: str(v) for k, v in paths.items()}) if isinstance(a, str) else a for a in template]


def files_in(folder):
    return sorted(os.listdir(folder))


def npy_bytes(value, allow_pickle=False):
    """What np.save writes for `value`: one .npy member of an .npz."""
    buffer = io.BytesIO()
    np.save(buffer, value, allow_pickle=allow_pickle)
    return buffer.getvalue()


def write_zip(path, members):
    """An .npz written by hand: {member name: bytes}."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, payload in members.items():
            archive.writestr(name, payload)


def as_members(arrays):
    return {f"{key}.npy": npy_bytes(value) for key, value in arrays.items()}


def agent_start_positions(data):
    """(E, A, 2) positions of the agents at the first recorded step, float64."""
    kinds = np.broadcast_to(data["node_kind"], (data["states"].shape[0], data["states"].shape[2]))[0]
    return data["states"][:, 0, kinds == ep.AGENT, :2].astype(np.float64)


def closest_pair(positions):
    """The smallest distance between two different points of any episode: positions (E, A, 2)."""
    dist = np.linalg.norm(positions[:, :, None] - positions[:, None], axis=-1)   # (E, A, A)
    A = positions.shape[1]
    dist[:, np.arange(A), np.arange(A)] = np.inf
    return float(dist.min())


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Good files every test reads (and must leave alone): episode files and a tiny trained model."""
    folder = tmp_path_factory.mktemp("inputs")
    data = ep.validate(sims.simulate("boids", 12, agents=3, steps=12, seed=0))
    ep.save(folder / "data.npz", data)
    ep.save(folder / "data20.npz", sims.simulate("boids", 12, agents=3, steps=20, seed=1))
    # Episodes of exactly the model's window (too short to predict a step) and one step longer.
    ep.save(folder / "short.npz", sims.simulate("boids", 4, agents=3, steps=TINY.window, seed=2))
    ep.save(folder / "just_long_enough.npz", sims.simulate("boids", 4, agents=3, steps=TINY.window + 1, seed=2))
    model = sn.train(data, TINY, out=str(folder / "model.npz"), log=lambda text: None)
    with np.load(folder / "data.npz") as npz:
        episode_arrays = {key: npz[key] for key in npz.files}
    with np.load(folder / "model.npz") as npz:
        checkpoint_arrays = {key: npz[key] for key in npz.files}
    return types.SimpleNamespace(
        folder=folder, data=data, model=model, data_path=folder / "data.npz", data20=folder / "data20.npz",
        short=folder / "short.npz", just_long_enough=folder / "just_long_enough.npz",
        model_path=folder / "model.npz", arrays={"episodes": episode_arrays, "checkpoint": checkpoint_arrays})


# ==== 1. Unreadable files, every reader ==========================================================

class Tripwire:
    """An object whose unpickling creates a folder: the proof that a reader ran a file's pickle."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return os.mkdir, (self.path,)


TRIPWIRE = "UNPICKLED"
PICKLE_ADVICE = ("allow_pickle", "pickle.load", "if you trust")     # NumPy's own words, lower case
# The key a hostile member takes the place of: a reader meets it whatever order it reads keys in.
HOSTILE_KEY = {"episodes": "states", "checkpoint": "scales/mean"}


def truncated(path, arrays, key):
    """A real .npz cut in half: the zip's central directory is gone."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue()[:len(buffer.getvalue()) // 2])


def pickled(path, arrays, key):
    """A good file with one member an object array, as np.save(allow_pickle=True) writes it."""
    tripwire = np.array([Tripwire(path.parent / TRIPWIRE)], dtype=object)
    write_zip(path, {**as_members(arrays), f"{key}.npy": npy_bytes(tripwire, allow_pickle=True)})


def header_only(shape):
    """The .npy header of a float64 array of `shape`, with no data behind it."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buffer.getvalue()


def huge(path, arrays, key, shape=(10**12,)):
    """A good file with one member whose header declares 8 TB (by default) and holds nothing."""
    write_zip(path, {**as_members(arrays), f"{key}.npy": header_only(shape)})


HOSTILE_FILES = {
    "empty file": lambda path, arrays, key: path.write_bytes(b""),
    "truncated zip": truncated,
    "random bytes": lambda path, arrays, key: path.write_bytes(np.random.default_rng(0).bytes(4096)),
    "text file": lambda path, arrays, key: path.write_text("x,y,vx,vy\n1.0,2.0,0.5,0.5\n" * 50),
    "pickled object": pickled,
    "huge .npy header": huge,
}

# (program, what it reads, arguments): {bad} is the hostile file, {tmp} the test's own folder.
READERS = {
    "sims show": (sims.main, "episodes", ["show", "{bad}", "--out", "{tmp}/picture.png"]),
    "sims stats": (sims.main, "episodes", ["stats", "{bad}"]),
    "train --data": (cli.main, "episodes", ["train", "--data", "{bad}", "--out", "{tmp}/m.npz", *TINY_FLAGS]),
    "eval --data": (cli.main, "episodes", ["eval", "--model", "{model}", "--data", "{bad}", "--steps", "1"]),
    "predict --data": (cli.main, "episodes", ["predict", "--model", "{model}", "--data", "{bad}",
                                             "--out", "{tmp}/rollout.png"]),
    "eval --model": (cli.main, "checkpoint", ["eval", "--model", "{bad}", "--data", "{data}", "--steps", "1"]),
    "predict --model": (cli.main, "checkpoint", ["predict", "--model", "{bad}", "--data", "{data}",
                                                "--out", "{tmp}/rollout.png"]),
    "train --resume": (cli.main, "checkpoint", ["train", "--data", "{data}", "--out", "{bad}", "--resume"]),
}


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("hostile", HOSTILE_FILES)
def test_every_reader_answers_an_unreadable_file_with_exit_2(hostile, reader, inputs, tmp_path, capsys):
    main, kind, template = READERS[reader]
    bad = tmp_path / "bad.npz"
    HOSTILE_FILES[hostile](bad, inputs.arrays[kind], HOSTILE_KEY[kind])
    before, content = files_in(tmp_path), bad.read_bytes()
    start = time.perf_counter()
    code, out, err = run(main, fill(template, bad=bad, tmp=tmp_path, data=inputs.data_path,
                                    model=inputs.model_path), capsys)
    assert code == 2, err
    assert UNREADABLE in err and str(bad) in err, err
    # No advice to load the pickle ("allow_pickle=True", "pickle.load()", "if you trust the file"):
    # unpickling runs the file's code. Saying that the file holds one is fine.
    for advice in PICKLE_ADVICE:
        assert advice not in err.lower(), err
    assert "wrote" not in out
    assert not (tmp_path / TRIPWIRE).exists(), "the reader unpickled the file's object"
    assert files_in(tmp_path) == before and bad.read_bytes() == content   # nothing written, nothing replaced
    assert time.perf_counter() - start < 5                                 # nothing read that is not there


def test_the_tripwire_fires_when_a_reader_unpickles(inputs, tmp_path):
    # The negative control of the tripwire above: a reader that allows pickles trips it.
    path = tmp_path / "bad.npz"
    pickled(path, inputs.arrays["episodes"], "states")
    with np.load(path, allow_pickle=True) as npz:
        npz["states"]
    assert (tmp_path / TRIPWIRE).is_dir()


LOADERS = {"ep.load": (ep.load, ep.DatasetError, "episodes"),
           "swarmnet.load_checkpoint": (sn.load_checkpoint, sn.CheckpointError, "checkpoint")}


@pytest.mark.parametrize("shape", [(10**12,), (2**27,)], ids=["8 TB", "1 GiB"])
@pytest.mark.parametrize("loader", LOADERS)
def test_a_huge_header_is_refused_without_allocating_what_it_claims(loader, shape, inputs, tmp_path):
    # 8 TB fails to allocate on most machines and so says nothing about the reader; 1 GiB usually
    # succeeds (untouched pages), and tracemalloc (which NumPy reports its buffers to) sees it.
    load, error, kind = LOADERS[loader]
    path = tmp_path / "huge.npz"
    huge(path, inputs.arrays[kind], HOSTILE_KEY[kind], shape)
    tracemalloc.start()
    try:
        with pytest.raises(error) as caught:
            load(str(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert UNREADABLE in str(caught.value) and str(path) in str(caught.value)
    assert peak < 64 * 2**20, f"the reader allocated {peak / 2**20:.0f} MiB for a file of {path.stat().st_size} bytes"


def test_the_allocation_check_sees_a_reader_that_believes_the_header(inputs, tmp_path):
    # The negative control of the test above: np.load allocates the declared 1 GiB before it reads.
    path = tmp_path / "huge.npz"
    huge(path, inputs.arrays["episodes"], "states", (2**27,))
    tracemalloc.start()
    try:
        with np.load(path) as npz, pytest.raises((ValueError, MemoryError)):
            npz["states"]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    if peak < 2**30:
        pytest.skip("this machine refused the 1 GiB allocation, so there is nothing to see")
    assert peak >= 2**30


# ==== 2. Output paths, checked before any work ===================================================

def refuse_writes_in(monkeypatch, folder):
    """Make every attempt to create, write or move a file into `folder` fail with PermissionError,
    as a read-only folder does. The tests run as root, for whom chmod 0o500 stops nothing, and
    os.access is left alone on purpose: it is the check that says yes when writes will fail
    (root, network file systems, ACLs)."""
    folder = os.path.abspath(folder)
    real = {"open": os.open, "builtin_open": builtins.open, "replace": os.replace, "rename": os.rename,
            "mkdir": os.mkdir}

    def inside(path):
        return not isinstance(path, int) and os.path.dirname(os.path.abspath(os.fsdecode(path))) == folder

    def refuse(path):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(path))

    def guarded_open(path, flags, *args, **kwargs):
        if inside(path) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            refuse(path)
        return real["open"](path, flags, *args, **kwargs)

    def guarded_builtin_open(file, mode="r", *args, **kwargs):
        if inside(file) and set(mode) & set("wax+"):
            refuse(file)
        return real["builtin_open"](file, mode, *args, **kwargs)

    def guarded_move(name):
        def move(src, dst, *args, **kwargs):
            if inside(dst):
                refuse(dst)
            return real[name](src, dst, *args, **kwargs)
        return move

    def guarded_mkdir(path, *args, **kwargs):
        if inside(path):
            refuse(path)
        return real["mkdir"](path, *args, **kwargs)

    monkeypatch.setattr(os, "open", guarded_open)
    monkeypatch.setattr(builtins, "open", guarded_builtin_open)
    monkeypatch.setattr(os, "replace", guarded_move("replace"))
    monkeypatch.setattr(os, "rename", guarded_move("rename"))
    monkeypatch.setattr(os, "mkdir", guarded_mkdir)


def test_refuse_writes_in_refuses_writes_there_only(tmp_path, monkeypatch):
    # The stand-in for a read-only folder: writes there fail, reads and writes elsewhere do not,
    # and os.access still says yes (as it does to root).
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "old.txt").write_text("old")
    refuse_writes_in(monkeypatch, locked)
    for write in (lambda: open(locked / "new.txt", "w"), lambda: os.open(locked / "new.txt", os.O_WRONLY | os.O_CREAT),
                  lambda: tempfile_in(locked), lambda: os.replace(tmp_path / "x", locked / "x")):
        with pytest.raises(PermissionError):
            write()
    assert (locked / "old.txt").read_text() == "old" and os.access(locked, os.W_OK)
    (tmp_path / "elsewhere.txt").write_text("fine")
    assert files_in(locked) == ["old.txt"]


def tempfile_in(folder):
    return tempfile.mkstemp(dir=folder, prefix=".partial-", suffix=".npz")


# (program, arguments, the output's suffix). TOO_MANY episodes: sims would never finish the work.
WRITERS = {
    "sims boids": (sims.main, ["boids", "--episodes", TOO_MANY, "--out", "{out}"], ".npz"),
    "sims show": (sims.main, ["show", "{data}", "--out", "{out}"], ".png"),
    "swarmnet train": (cli.main, ["train", "--data", "{data}", "--out", "{out}", *TINY_FLAGS], ".npz"),
    "swarmnet predict": (cli.main, ["predict", "--model", "{model}", "--data", "{data}", "--out", "{out}"], ".png"),
}
BAD_OUTS = ("an existing folder", "a folder that refuses writes")


@pytest.mark.parametrize("bad_out", BAD_OUTS)
@pytest.mark.parametrize("writer", WRITERS)
def test_an_unwritable_out_fails_before_any_work_naming_it(writer, bad_out, inputs, tmp_path, monkeypatch,
                                                           capsys):
    main, template, suffix = WRITERS[writer]
    if bad_out == "an existing folder":
        watched, out = tmp_path, tmp_path / f"sub{suffix}"
        out.mkdir()
    else:
        watched = tmp_path / "locked"
        watched.mkdir()
        out = watched / f"out{suffix}"
        refuse_writes_in(monkeypatch, watched)
    before = files_in(watched)
    code, stdout, err = run(main, fill(template, out=out, data=inputs.data_path, model=inputs.model_path), capsys)
    assert code == 2, err
    assert str(out) in err, err
    assert ".partial-" not in err, err                      # the user never named a temporary file
    for sign_of_work in ("training", "stage", "wrote", "episodes x"):
        assert sign_of_work not in stdout, stdout
    assert files_in(watched) == before
    if bad_out == "an existing folder":
        assert out.is_dir() and files_in(out) == []


@pytest.mark.parametrize("spelling", ["the same path", "another spelling of it"])
def test_train_refuses_to_write_its_checkpoint_over_its_data(spelling, inputs, tmp_path, capsys):
    data = tmp_path / "d.npz"
    shutil.copy(inputs.data_path, data)
    (tmp_path / "sub").mkdir()
    out = data if spelling == "the same path" else tmp_path / "sub" / ".." / "d.npz"
    content = data.read_bytes()
    code, stdout, err = run(cli.main, ["train", "--data", data, "--out", out, *TINY_FLAGS], capsys)
    assert code == 2, err
    assert "--data" in err or (str(data) in err and str(out) in err), err
    assert "training" not in stdout
    assert data.read_bytes() == content                     # the data file is not overwritten
    assert files_in(tmp_path) == ["d.npz", "sub"]           # and no learning curve or checkpoint appeared


# ==== 3. Temporary files =========================================================================

KILLED_WRITER = """
import os, sys
sys.path.insert(0, {root!r})
import episodes as ep
import sims
data = sims.simulate("boids", 3, steps=10)

def killed(*args, **kwargs):
    os._exit(9)               # killed after writing the temporary file, before renaming it into place

os.replace = os.rename = killed
ep.save({target!r}, data)
"""


def test_a_killed_writer_leaves_a_partial_file_named_after_its_pid_which_the_next_write_clears(tmp_path):
    target = tmp_path / "d.npz"
    writer = subprocess.Popen([sys.executable, "-c", KILLED_WRITER.format(root=ROOT, target=str(target))])
    assert writer.wait(timeout=60) == 9, "the writer finished without renaming through os.replace or os.rename"
    left = files_in(tmp_path)
    assert len(left) == 1 and re.fullmatch(rf"\.partial-{writer.pid}-[^/]+\.npz", left[0]), left
    # That process has gone: the next write into the folder removes its left-over.
    ep.save(tmp_path / "e.npz", sims.simulate("boids", 3, steps=10))
    assert files_in(tmp_path) == ["e.npz"]


WRITE_INTO = {
    "ep.save": lambda path, inputs: ep.save(path, inputs.data),
    "swarmnet.save_checkpoint": lambda path, inputs: sn.save_checkpoint(str(path), inputs.model),
}


@pytest.mark.parametrize("write", WRITE_INTO)
def test_a_write_clears_partial_files_of_dead_writers_only(write, inputs, tmp_path):
    dead = tmp_path / f".partial-{DEAD_PID}-abc.npz"
    alive = tmp_path / f".partial-{os.getpid()}-abc.npz"    # this process: it may be writing it now
    for path in (dead, alive, tmp_path / "keep.npz", tmp_path / "notes.txt"):
        path.write_bytes(b"left here")
    WRITE_INTO[write](tmp_path / "d.npz", inputs)
    assert not dead.exists()
    assert alive.read_bytes() == b"left here"
    assert files_in(tmp_path) == sorted([alive.name, "d.npz", "keep.npz", "notes.txt"])


# ==== 4. Permissions of written files ============================================================

@pytest.mark.parametrize("umask", [0o022, 0o002], ids=oct)
@pytest.mark.parametrize("write", WRITE_INTO)
def test_written_files_get_the_mode_of_a_new_file(write, umask, inputs, tmp_path):
    # Not 0o600, mkstemp's mode: a data set or model written for others to read must be readable.
    old = os.umask(umask)
    try:
        WRITE_INTO[write](tmp_path / "d.npz", inputs)
    finally:
        os.umask(old)
    assert oct(stat.S_IMODE(os.stat(tmp_path / "d.npz").st_mode)) == oct(0o666 & ~umask)


# ==== 5. Values that pass a shallow check and break later ========================================

def beyond_float32(data):
    states = np.array(data["states"], dtype=np.float64)
    states[0, 3, 1, 0] = 1e39                               # finite in float64, inf in the model's float32
    return {**data, "states": states}


# mutation of the episode arrays -> fragments the message must all contain
BAD_EPISODE_VALUES = {
    "complex dt": (lambda d: {**d, "dt": np.complex128(0.3)}, ["'dt'"]),
    "states beyond float32": (beyond_float32, ["'states'", "float32"]),
}


@pytest.mark.parametrize("mutate, fragments", BAD_EPISODE_VALUES.values(), ids=BAD_EPISODE_VALUES.keys())
def test_an_episode_value_that_would_break_training_is_refused_on_reading(mutate, fragments, inputs, tmp_path,
                                                                         capsys):
    path = tmp_path / "bad.npz"
    np.savez(path, **mutate(inputs.arrays["episodes"]))
    with pytest.raises(ep.DatasetError) as caught:
        ep.load(str(path))
    for fragment in fragments:
        assert fragment in str(caught.value)
    code, out, err = run(cli.main, ["train", "--data", path, "--out", tmp_path / "m.npz", *TINY_FLAGS], capsys)
    assert code == 2 and all(fragment in err for fragment in fragments), err
    assert files_in(tmp_path) == ["bad.npz"]


def set_config(**fields):
    """A change to a checkpoint's stored configuration (a JSON string)."""
    return lambda value: np.array(json.dumps({**json.loads(str(value)), **fields}))


# key -> (how to change its value, words one of which the message must contain (whole words))
BAD_CHECKPOINT_VALUES = {
    "scales/std zero": ("scales/std", np.zeros_like, ["scales/std"]),
    "scales/std NaN": ("scales/std", lambda v: np.full_like(v, np.nan), ["scales/std"]),
    "scales/std negative": ("scales/std", np.negative, ["scales/std"]),
    "scales/std shape (3,)": ("scales/std", lambda v: v[:3], ["scales/std"]),
    "scales/delta zero": ("scales/delta", np.zeros_like, ["scales/delta"]),
    "scales/delta NaN": ("scales/delta", lambda v: np.where(np.arange(4) == 2, np.nan, v), ["scales/delta"]),
    "scales/delta shape (2, 2)": ("scales/delta", lambda v: np.ones((2, 2), v.dtype), ["scales/delta"]),
    "scales/skip zero": ("scales/skip", lambda v: np.float64(0), ["scales/skip"]),
    "scales/skip NaN": ("scales/skip", lambda v: np.float64(np.nan), ["scales/skip"]),
    "scales/mean NaN": ("scales/mean", lambda v: np.full_like(v, np.nan), ["scales/mean"]),
    "config edge [-3]": ("config", set_config(edge=[-3]), ["config", "edge"]),
    "config kernel 0": ("config", set_config(kernel=0), ["config", "kernel"]),
}


def names_one_of(words, text):
    # Whole words: 'configuration' does not name the key 'config', nor weight 'edge1.0.W' the field 'edge'.
    return any(re.search(rf"(?<![\w/]){re.escape(word)}(?![\w/])", text) for word in words)


@pytest.mark.parametrize("key, change, words", BAD_CHECKPOINT_VALUES.values(), ids=BAD_CHECKPOINT_VALUES.keys())
def test_a_checkpoint_value_that_would_break_predictions_is_refused_naming_the_key(key, change, words, inputs,
                                                                                  tmp_path, capsys):
    arrays = dict(inputs.arrays["checkpoint"])
    arrays[key] = change(arrays[key])
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(sn.CheckpointError) as caught:
        sn.load_checkpoint(str(path))
    assert names_one_of(words, str(caught.value)) and str(path) in str(caught.value), str(caught.value)
    code, out, err = run(cli.main, ["eval", "--model", path, "--data", inputs.data_path, "--steps", "1"], capsys)
    assert code == 2 and names_one_of(words, err), err


def test_a_checkpoint_whose_configuration_claims_huge_layers_is_refused_without_building_them(inputs, tmp_path):
    # Widths of a billion would be terabytes of weights: the check compares the stored weights'
    # shapes with the configuration's layout, which it computes without allocating a weight.
    arrays = dict(inputs.arrays["checkpoint"])
    arrays["config"] = set_config(edge=[10**9, 8])(arrays["config"])
    np.savez(tmp_path / "huge.npz", **arrays)
    tracemalloc.start()
    try:
        with deadline(5), pytest.raises(sn.CheckpointError, match="edge1.0.W"):
            sn.load_checkpoint(str(tmp_path / "huge.npz"))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20


def test_the_bad_checkpoint_base_is_itself_valid(inputs, tmp_path):
    # So every refusal above is due to its one change.
    np.savez(tmp_path / "good.npz", **inputs.arrays["checkpoint"])
    assert sn.load_checkpoint(str(tmp_path / "good.npz")).config == TINY


# ==== 6. Divergence ==============================================================================

def test_a_nan_validation_score_stops_training_with_training_error(inputs, tmp_path, monkeypatch):
    monkeypatch.setattr(sn, "evaluate_windows", lambda *args, **kwargs: float("nan"))
    with pytest.raises(sn.TrainingError, match="validation"):
        sn.train(inputs.data, TINY, out=str(tmp_path / "m.npz"), log=lambda text: None)
    assert files_in(tmp_path) == []                         # no epoch was good: nothing to keep


def test_a_nan_after_a_good_epoch_keeps_the_good_epochs_checkpoint(inputs, tmp_path, monkeypatch):
    scores = iter([0.5, float("nan")])
    monkeypatch.setattr(sn, "evaluate_windows", lambda *args, **kwargs: next(scores))
    with pytest.raises(sn.TrainingError):
        sn.train(inputs.data, dataclasses.replace(TINY, epochs=(2,)), out=str(tmp_path / "m.npz"),
                 log=lambda text: None)
    history = sn.load_checkpoint(str(tmp_path / "m.npz")).info["history"]
    assert [record["val"] for record in history] == [0.5]


def test_cli_divergence_exits_1_without_writing(inputs, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sn, "evaluate_windows", lambda *args, **kwargs: float("nan"))
    code, out, err = run(cli.main, ["train", "--data", inputs.data_path, "--out", tmp_path / "m.npz",
                                   *TINY_FLAGS], capsys)
    assert code == 1, err
    assert "non-finite" in err and "wrote" not in out
    assert files_in(tmp_path) == []                         # neither m.npz nor m_history.png


# ==== 7. Flags out of range ======================================================================

# (program, arguments, words one of which the message must contain). {out} is in the test's folder.
TRAIN = ["train", "--data", "{data}", "--out", "{out}/m.npz"]
BAD_FLAGS = {
    "train --max-minutes nan": (cli.main, TRAIN + TINY_FLAGS + ["--max-minutes", "nan"], ["--max-minutes"]),
    "train --epoch-scale nan": (cli.main, TRAIN + TINY_FLAGS + ["--epoch-scale", "nan"], ["--epoch-scale"]),
    "train --epoch-scale inf": (cli.main, TRAIN + TINY_FLAGS + ["--epoch-scale", "inf"], ["--epoch-scale"]),
    "train --horizons 60 on 20-step episodes": (
        cli.main, ["train", "--data", "{data20}", "--out", "{out}/m.npz", "--conv", "4", "4", "4", "--edge", "8",
                  "--node", "8", "--horizons", "60", "--epochs", "1"], ["--horizons", "horizons"]),
    "train --seed -1": (cli.main, TRAIN + TINY_FLAGS + ["--seed", "-1"], ["--seed"]),
    "train --split-seed -1": (cli.main, TRAIN + TINY_FLAGS + ["--split-seed", "-1"], ["--split-seed"]),
    "eval --steps 0": (cli.main, ["eval", "--model", "{model}", "--data", "{data}", "--steps", "0"], ["--steps"]),
    "bench --batch 0": (cli.main, ["bench", "--batch", "0", "--seconds", "0.01"], ["--batch"]),
    "bench --seconds 0": (cli.main, ["bench", "--seconds", "0"], ["--seconds"]),
    "bench --seconds nan": (cli.main, ["bench", "--seconds", "nan"], ["--seconds"]),
    "bench --threads 0": (cli.main, ["bench", "--threads", "0", "--seconds", "0.01"], ["--threads"]),
}


@pytest.mark.parametrize("main, template, words", BAD_FLAGS.values(), ids=BAD_FLAGS.keys())
def test_a_flag_out_of_range_exits_2_naming_it_and_leaves_nothing(main, template, words, inputs, tmp_path, capsys):
    code, out, err = run(main, fill(template, data=inputs.data_path, data20=inputs.data20, model=inputs.model_path,
                                    out=tmp_path), capsys, seconds=10)
    assert code == 2, err
    assert any(word in err for word in words), err
    assert "training" not in out and "stage" not in out     # refused before the work
    assert files_in(tmp_path) == []                         # no checkpoint, no *_history.png


def test_predict_on_episodes_shorter_than_the_window_plus_one_says_so(inputs, tmp_path, capsys):
    code, out, err = run(cli.main, ["predict", "--model", inputs.model_path, "--data", inputs.short,
                                   "--out", tmp_path / "rollout.png"], capsys)
    assert code == 2, err
    assert "steps" in err and "need at least one array" not in err, err
    assert files_in(tmp_path) == []


def test_predict_works_on_episodes_of_the_window_plus_one(inputs, tmp_path, capsys):
    # The boundary of the refusal above: one step to predict is enough.
    code, out, err = run(cli.main, ["predict", "--model", inputs.model_path, "--data", inputs.just_long_enough,
                                   "--out", tmp_path / "rollout.png"], capsys)
    assert code == 0, err
    assert (tmp_path / "rollout.png").read_bytes()[:4] == b"\x89PNG"


# ==== 8. Simulator extremes ======================================================================

# arguments -> words one of which the message must contain
SIMULATOR_EXTREMES = {
    "10**9 steps x 10**6 episodes": (["boids", "--steps", 10**9, "--episodes", 10**6], ["GiB", "memory"]),
    "dt 1e300": (["boids", "--episodes", 3, "--steps", 5, "--dt", "1e300"], ["dt"]),
    "dt 11 (above 10)": (["boids", "--episodes", 3, "--steps", 5, "--dt", "11"], ["dt"]),
    # 0.3 / 1e-9 = 3e8 sub-steps per recorded step: years of work.
    "max_substep 1e-9": (["social", "--episodes", 2, "--steps", 3, "--set", "max_substep=1e-9"],
                         ["max_substep", "sub-steps"]),
}


@pytest.mark.parametrize("args, words", SIMULATOR_EXTREMES.values(), ids=SIMULATOR_EXTREMES.keys())
def test_a_simulation_beyond_reason_is_refused_at_once(args, words, tmp_path, capsys):
    start = time.perf_counter()
    code, out, err = run(sims.main, args + ["--out", tmp_path / "d.npz"], capsys, seconds=10)
    assert code == 2, err
    assert any(word in err for word in words), err
    assert files_in(tmp_path) == []
    assert time.perf_counter() - start < 5


def test_dt_10_is_still_accepted(tmp_path, capsys):
    # The top of the accepted range (0, 10]: the refusals above are not of every large dt.
    code, out, err = run(sims.main, ["boids", "--episodes", 2, "--steps", 3, "--dt", 10, "--out", tmp_path / "d.npz"],
                         capsys)
    assert code == 0, err
    assert ep.load(str(tmp_path / "d.npz"))["dt"] == 10


def test_a_crowded_social_start_has_no_overlapping_bodies_or_is_refused(tmp_path, capsys):
    # 200 bodies of radius 3 in the 160 x 160 start square fill a fifth of it: either place them all
    # apart, quickly, or say that they do not fit. Either way, no traceback and no overlap.
    out = tmp_path / "d.npz"
    code, stdout, err = run(sims.main, ["social", "--agents", 200, "--episodes", 2, "--steps", 10, "--out", out],
                            capsys, seconds=20)
    if code == 2:
        assert "agents" in err and files_in(tmp_path) == [], err
        return
    assert code == 0, err
    data = ep.load(str(out))
    params = data["meta"]["params"]
    agents = agent_start_positions(data)                                    # (E, A, 2)
    assert closest_pair(agents) >= 2 * params["radius"] - 1e-4
    kinds = data["node_kind"]
    obstacles = data["states"][:, 0, kinds == ep.OBSTACLE, :2].astype(np.float64)   # (E, K, 2)
    to_obstacles = np.linalg.norm(agents[:, :, None] - obstacles[:, None], axis=-1)
    assert to_obstacles.min() >= params["radius"] + params["obstacle_radius"] - 1e-4


# ==== 9. Which file is the training file =========================================================

def without_agent_edges(data):
    """The same states, with the agent -> agent edges removed from the graph."""
    edge_type = np.array(data["edge_type"])
    edge_type[edge_type == ep.AGENT_EDGE] = ep.NO_EDGE
    return {**data, "edge_type": edge_type}


def obstacle_as_goal(data):
    """The same states, with the obstacle relabelled a second goal (and its edges with it)."""
    node_kind = np.where(np.asarray(data["node_kind"]) == ep.OBSTACLE, ep.GOAL, data["node_kind"])
    return {**data, "node_kind": node_kind.astype(np.int8), "edge_type": ep.edge_types(node_kind)}


OTHER_GRAPHS = {"edge_type without agent edges": without_agent_edges, "node_kind changed": obstacle_as_goal}


@pytest.mark.parametrize("change", OTHER_GRAPHS.values(), ids=OTHER_GRAPHS.keys())
def test_a_file_with_the_same_states_and_another_graph_is_not_the_training_file(change, inputs):
    other = ep.validate(change(inputs.data))              # a legitimate file of its own
    assert np.array_equal(other["states"], inputs.data["states"])
    lines = []
    chosen = evaluation.held_out_episodes(inputs.model, other, lines.append)
    assert np.array_equal(chosen, np.arange(len(other["states"])))
    assert not any("training file" in line for line in lines)


def test_the_training_file_itself_is_still_recognised(inputs):
    lines = []
    chosen = evaluation.held_out_episodes(inputs.model, ep.load(str(inputs.data_path)), lines.append)
    assert sorted(chosen.tolist()) == sorted(inputs.model.info["split"]["test"])
    assert len(chosen) < len(inputs.data["states"]) and any("training file" in line for line in lines)


# ==== 10. What already works keeps working =======================================================

def episodes_with(**changes):
    """The good episode file's arrays with some keys changed (None removes the key)."""
    return lambda inputs: {k: v for k, v in {**inputs.arrays["episodes"], **changes}.items() if v is not None}


def set_episode_value(key, index, value):
    def make(inputs):
        array = np.array(inputs.arrays["episodes"][key])
        array[index] = value
        return {**inputs.arrays["episodes"], key: array}
    return make


def checkpoint_without(key):
    return lambda inputs: {k: v for k, v in inputs.arrays["checkpoint"].items() if k != key}


def checkpoint_with(key, value):
    return lambda inputs: {**inputs.arrays["checkpoint"], key: value}


# (program, arguments with {bad} the malformed file, its arrays, the message fragment)
KEEP_WORKING = {
    "stats: no states": (sims.main, ["stats", "{bad}"], episodes_with(states=None), "'states'"),
    "show: dt zero": (sims.main, ["show", "{bad}", "--out", "{tmp}/p.png"], episodes_with(dt=np.float64(0)), "'dt'"),
    "train: NaN in states": (cli.main, ["train", "--data", "{bad}", "--out", "{tmp}/m.npz", *TINY_FLAGS],
                             set_episode_value("states", (1, 2, 3, 0), np.nan), "'states'"),
    "eval: node_kind 5": (cli.main, ["eval", "--model", "{model}", "--data", "{bad}", "--steps", "1"],
                          set_episode_value("node_kind", 3, 5), "'node_kind'"),
    "predict: self-loop": (cli.main, ["predict", "--model", "{model}", "--data", "{bad}", "--out", "{tmp}/p.png"],
                           set_episode_value("edge_type", (3, 3), ep.AGENT_EDGE), "'edge_type'"),
    "eval: an episode file as --model": (cli.main, ["eval", "--model", "{bad}", "--data", "{data}"],
                                         episodes_with(), "not a SwarmNet checkpoint"),
    "eval: a weight missing": (cli.main, ["eval", "--model", "{bad}", "--data", "{data}"],
                               checkpoint_without("param/out.W"), "is missing"),
    "predict: a weight with NaN": (cli.main, ["predict", "--model", "{bad}", "--data", "{data}", "--out",
                                             "{tmp}/p.png"],
                                   lambda inputs: {**inputs.arrays["checkpoint"],
                                                   "param/out.b": np.full(4, np.nan, np.float32)}, "non-finite"),
    "eval: config not JSON": (cli.main, ["eval", "--model", "{bad}", "--data", "{data}"],
                              checkpoint_with("config", np.array("{conv: [4")), "damaged configuration"),
    "resume: a model without training state": (
        cli.main, ["train", "--data", "{data}", "--out", "{bad}", "--resume"],
        lambda inputs: {k: v for k, v in inputs.arrays["checkpoint"].items() if not k.startswith("resume")},
        "no training state"),
}


@pytest.mark.parametrize("main, template, arrays, fragment", KEEP_WORKING.values(), ids=KEEP_WORKING.keys())
def test_malformed_arrays_keep_their_clear_messages(main, template, arrays, fragment, inputs, tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays(inputs))
    code, out, err = run(main, fill(template, bad=bad, tmp=tmp_path, data=inputs.data_path,
                                    model=inputs.model_path), capsys)
    assert code == 2, err
    assert fragment in err and str(bad) in err, err
    assert files_in(tmp_path) == ["bad.npz"]


def test_a_file_that_cannot_be_opened_gets_the_same_clear_answer(inputs, tmp_path, monkeypatch):
    # Tests run as root, whom chmod does not stop: the refusal is simulated where the file is opened.
    path = tmp_path / "locked.npz"
    path.write_bytes(inputs.data_path.read_bytes())
    real_zip = zipfile.ZipFile

    def locked(file, *args, **kwargs):
        if os.fspath(file) == str(path):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_zip(file, *args, **kwargs)
    monkeypatch.setattr(ep.zipfile, "ZipFile", locked)
    with pytest.raises(ep.DatasetError, match="not a readable .npz file .*cannot be opened"):
        ep.load(str(path))


# ==== 11. meta is free-form, optional, untrusted JSON ============================================

# meta as a writer other than sims.py might leave it: each reader draws, counts or evaluates with
# the defaults, or refuses naming meta; none gives a traceback.
ODD_METAS = {
    "params a list": {"simulator": "boids", "params": [1, 2]},
    "simulator a list": {"simulator": ["boids"], "variant": "authors", "agents": 5, "obstacles": 1},
    "params of the wrong kind": {"simulator": "boids", "params": {"obstacle_radius": "big", "max_speed": None}},
    "an unknown parameter": {"simulator": "boids", "params": {"warp": 9}},
    "a negative radius": {"simulator": "boids", "params": {"obstacle_radius": -8}},
    "noise a number": {"simulator": "boids", "params": {}, "noise": 3},
    "variant an object": {"simulator": "boids", "variant": {}, "params": {}},
    "counts as text": {"simulator": "boids", "params": {}, "obstacles": "one", "steps": "12", "dt": "0.3"},
}
# (program, arguments; {odd} is the file with the odd meta, {oddmodel} a model trained on it)
META_READERS = {
    "sims show": (sims.main, ["show", "{odd}", "--out", "{tmp}/picture.png"]),
    "sims stats": (sims.main, ["stats", "{odd}"]),
    "eval": (cli.main, ["eval", "--model", "{model}", "--data", "{odd}", "--steps", "1"]),
    "predict": (cli.main, ["predict", "--model", "{model}", "--data", "{odd}", "--out", "{tmp}/rollout.png"]),
    "sample --continuations": (cli.main, ["sample", "--model", "{model}", "--data", "{odd}", "--samples", "4",
                                         "--steps", "3", "--continuations", "4", "--out", "{tmp}/s.png"]),
    "calibrate": (cli.main, ["calibrate", "--model", "{model}", "--data", "{odd}", "--windows", "1", "--samples", "4",
                            "--steps", "3"]),
    "eval --sizes of a model trained on it": (cli.main, ["eval", "--model", "{oddmodel}", "--sizes", "4",
                                                        "--size-episodes", "2", "--steps", "1"]),
    "robots with a model trained on it": ("robots", ["--model", "{oddmodel}", "--episodes", "1", "--steps", "9"]),
}


@pytest.fixture(scope="module")
def odd_files(inputs, tmp_path_factory):
    """{case: (episode file with that meta, a model trained on it)}."""
    folder, files = tmp_path_factory.mktemp("odd_meta"), {}
    for i, (case, meta) in enumerate(ODD_METAS.items()):
        path, model = folder / f"odd{i}.npz", folder / f"odd{i}_model.npz"
        np.savez(path, **{**inputs.arrays["episodes"], "meta": np.array(json.dumps(meta))})
        sn.train(ep.load(str(path)), TINY, out=str(model), log=lambda text: None)
        files[case] = (path, model)
    return files


@pytest.mark.parametrize("reader", META_READERS)
@pytest.mark.parametrize("case", ODD_METAS)
def test_an_odd_meta_is_read_with_the_defaults_or_refused_naming_meta(case, reader, odd_files, inputs, tmp_path,
                                                                     capsys):
    import robots
    main, template = META_READERS[reader]
    main = robots.main if main == "robots" else main
    odd, odd_model = odd_files[case]
    code, out, err = run(main, fill(template, odd=odd, oddmodel=odd_model, model=inputs.model_path, tmp=tmp_path),
                         capsys, seconds=60)
    assert code == 0 or (code == 2 and "meta" in err and "Traceback" not in err), (code, err)


def test_a_reader_that_needs_the_simulator_says_what_in_meta_is_wrong(odd_files, inputs, tmp_path, capsys):
    odd, _ = odd_files["params a list"]
    code, _, err = run(cli.main, ["calibrate", "--model", inputs.model_path, "--data", odd, "--windows", "1",
                                 "--samples", "4", "--steps", "3"], capsys)
    assert code == 2 and "its meta: 'params' is [1, 2]; expected a JSON object of boids's parameters" in err, err
    assert sims.made_by({"simulator": "boids", "params": {"obstacle_radius": 5}})[2].obstacle_radius == 5
