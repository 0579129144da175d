"""episodes.py: the episode file format that every module reads and writes (README, "The episode file").

One .npz file, readable with numpy.load alone: states (E, T, N, 4), node_kind, edge_type, dt and
an optional JSON meta. Reading checks every key, shape, dtype and value, and refuses hostile
files (pickles, headers that claim more bytes than the file holds) before allocating anything.
"""
import json
import math
import os
import secrets
import zipfile
import zlib

import numpy as np

# Shape legend: E episodes, T recorded steps, N nodes (context first, then agents).

# ---- 1. Nodes, edges and the checks -------------------------------------------------------------

AGENT, GOAL, OBSTACLE = 0, 1, 2                        # node_kind values
NO_EDGE, GOAL_EDGE, OBSTACLE_EDGE, AGENT_EDGE = 0, 1, 2, 3  # edge_type values: who influences an agent
FORMAT_VERSION = 1
FLOAT32_LIMIT = float(np.finfo(np.float32).max)   # states beyond it become inf when training casts them


class DatasetError(ValueError):
    """An episode file (or the arrays for one) is not in the format; the message says what and where."""


def edge_types(node_kind):
    """Who influences whom, edge_type[src, dst], for one node layout (N,) -> (N, N): context nodes
    and agents send to every other agent; nothing is sent to a context node, which is not predicted."""
    node_kind = np.asarray(node_kind)
    is_agent = node_kind == AGENT
    types = np.zeros((len(node_kind), len(node_kind)), dtype=np.int8)   # (N, N)
    for kind, edge in ((GOAL, GOAL_EDGE), (OBSTACLE, OBSTACLE_EDGE), (AGENT, AGENT_EDGE)):
        types[np.ix_(node_kind == kind, is_agent)] = edge
    np.fill_diagonal(types, NO_EDGE)
    return types


def episode_kinds(data, episode):
    """The node kinds (N,) of one episode, whether the dict's node_kind is one layout (N,) or one per episode (E, N)."""
    node_kind = np.asarray(data["node_kind"])
    return node_kind if node_kind.ndim == 1 else node_kind[episode]


def _fail(key, found, expected):
    raise DatasetError(f"'{key}': found {found}; expected {expected}")


def validate(data):
    """Check every key, shape, dtype and value of an episode dict, raising DatasetError naming the key,
    what was found and what was expected; returns it with `meta` parsed to a dict, nothing reshaped."""
    missing = [key for key in ("states", "node_kind", "edge_type", "dt") if key not in data]
    if missing:
        _fail(missing[0], f"no such key (keys: {sorted(data)})", "the keys states, node_kind, edge_type, dt "
              "(and optionally meta)")
    states = np.asarray(data["states"])
    if states.ndim != 4 or states.shape[-1] != 4:
        _fail("states", f"shape {states.shape}", "shape (E, T, N, 4): episodes, steps, nodes, [x, y, vx, vy]")
    if not np.issubdtype(states.dtype, np.floating):
        _fail("states", f"dtype {states.dtype}", "a floating-point dtype (float32 or float64)")
    E, T, N, _ = states.shape
    if E < 1 or T < 2 or N < 1:
        _fail("states", f"shape {states.shape}", "at least 1 episode, 2 steps and 1 node")
    outside = ~(np.abs(states) <= FLOAT32_LIMIT)                 # nan and inf too
    if outside.any():
        bad = np.argwhere(outside)[0]
        _fail("states", f"{states[tuple(bad)]:.3g} at [episode, step, node, component] = {bad.tolist()}",
              f"finite numbers within float32's range (+-{FLOAT32_LIMIT:.3g}), in which training and evaluation "
              f"compute (rescale your units)")
    node_kind, edge_type = _checked_graph(data, states.shape)
    dt = np.asarray(data["dt"])
    real = np.issubdtype(dt.dtype, np.floating) or np.issubdtype(dt.dtype, np.integer)
    if dt.shape != () or not real or not (np.isfinite(dt) and dt > 0):
        _fail("dt", f"{dt!r}", "one positive finite number (seconds between recorded steps)")
    return {**data, "states": states, "node_kind": node_kind, "edge_type": edge_type, "dt": float(dt),
            "meta": _parsed_meta(data.get("meta", "{}"))}


def _checked_ints(data, key, shapes, values, meaning, states_shape):
    """data[key] as an array, checked to have one of `shapes`, an integer dtype and only `values` (`meaning`)."""
    array = np.asarray(data[key])
    if array.shape not in shapes:
        _fail(key, f"shape {array.shape}", f"{' or '.join(map(str, shapes))} to match states {states_shape}")
    if not np.issubdtype(array.dtype, np.integer):
        _fail(key, f"dtype {array.dtype}", "an integer dtype")
    if not np.isin(array, values).all():
        _fail(key, f"values {np.unique(array).tolist()}", meaning)
    return array


def _checked_graph(data, shape):
    """validate()'s checks of node_kind and edge_type against states of `shape`: (node_kind, edge_type)."""
    E, _, N, _ = shape
    node_kind = _checked_ints(data, "node_kind", ((N,), (E, N)), (AGENT, GOAL, OBSTACLE),
                              "0 (agent), 1 (goal) or 2 (obstacle)", shape)
    kinds = np.broadcast_to(node_kind, (E, N))          # (E, N), a view
    if not (kinds == AGENT).any(axis=1).all():
        _fail("node_kind", f"episode {int(np.argmin((kinds == AGENT).any(axis=1)))} without agents",
              "at least one agent (0) in every episode")
    edge_type = _checked_ints(data, "edge_type", ((N, N), (E, N, N)), (NO_EDGE, GOAL_EDGE, OBSTACLE_EDGE, AGENT_EDGE),
                              "0 (none), 1 (goal->agent), 2 (obstacle->agent), 3 (agent->agent)", shape)
    edges = np.broadcast_to(edge_type, (E, N, N))       # (E, N, N)
    if np.diagonal(edges, axis1=1, axis2=2).any():
        _fail("edge_type", "an edge from a node to itself", "0 on the diagonal (no self-loops)")
    for edge, kind in {GOAL_EDGE: GOAL, OBSTACLE_EDGE: OBSTACLE, AGENT_EDGE: AGENT}.items():
        e, src, dst = np.nonzero(edges == edge)
        wrong = (kinds[e, src] != kind) | (kinds[e, dst] != AGENT)
        if wrong.any():
            i = int(np.argmax(wrong))
            _fail("edge_type", f"type {edge} on edge {src[i]}->{dst[i]} of episode {e[i]} between a "
                  f"node of kind {kinds[e[i], src[i]]} and a node of kind {kinds[e[i], dst[i]]}",
                  f"type {edge} only from a node of kind {kind} to an agent (kind 0)")
    return node_kind, edge_type


def _parsed_meta(meta):
    """validate()'s reading of meta: a dict, or a JSON string (or 0-d array of one) of a dict."""
    if isinstance(meta, np.ndarray):
        meta = meta.item() if meta.shape == () else meta
    if isinstance(meta, str):
        try:
            meta = json.loads(meta)
        except json.JSONDecodeError as err:
            _fail("meta", f"text that is not JSON ({err})", "a JSON string")
    if not isinstance(meta, dict):
        _fail("meta", f"{type(meta).__name__}", "a JSON object (a dict) or a JSON string of one")
    return meta


# ---- 2. Writing and reading files ---------------------------------------------------------------

def save(path, data):
    """Write an episode dict to `path` (.npz, readable with numpy.load alone), atomically (write_npz)."""
    data = validate(data)
    if not str(path).endswith(".npz"):
        raise DatasetError(f"output '{path}': expected a file name ending in .npz")
    arrays = {key: np.asarray(value) for key, value in data.items() if key != "meta"}
    arrays["meta"] = np.array(json.dumps(data["meta"], sort_keys=True))
    write_npz(path, arrays)


PARTIAL = ".partial-"    # a file being written: .partial-<writer's process id>-<random>.npz beside its target


def write_npz(path, arrays):
    """np.savez to a temporary file beside `path`, then rename it into place, so that an interrupted write
    leaves the old file or none; errors name `path`, not the temporary (docs/simulators.md)."""
    folder = os.path.dirname(os.path.abspath(path))
    remove_stale_partials(folder)
    tmp = os.path.join(folder, f"{PARTIAL}{os.getpid()}-{secrets.token_hex(4)}.npz")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as err:
        raise OSError(f"'{path}': cannot be written ({err.strerror or err})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException as err:
        os.unlink(tmp)
        if isinstance(err, OSError):
            raise OSError(f"'{path}': writing failed ({err.strerror or err}); nothing was written") from None
        raise


def remove_stale_partials(folder):
    """Delete the .partial-<pid>-*.npz files in `folder` whose writer process no longer runs."""
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        pid = name[len(PARTIAL):].split("-", 1)[0]
        if name.startswith(PARTIAL) and name.endswith(".npz") and pid.isdigit() and not _running(int(pid)):
            try:
                os.unlink(os.path.join(folder, name))
            except OSError:
                pass                                   # another process cleaned it up first


def _running(pid):
    """Whether a process with this id exists (signal 0 checks without sending anything)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        pass                                           # another user's process, or an id the OS rejects
    return True


def read_npz(path, error=DatasetError, what="an episode file"):
    """Every array of an .npz file as a dict, or `error` saying why the file cannot be read. Each
    header is read first, so that a pickle, or a header declaring more bytes than the archive holds
    or than this machine's memory, is refused before anything is allocated."""
    def unreadable(reason):
        return error(f"'{path}': not a readable .npz file ({reason}); expected {what} (.npz, numpy.savez)")

    if os.path.isdir(path):
        raise unreadable("it is a folder")
    try:
        if os.path.getsize(path) == 0:
            raise unreadable("the file is empty")
        with zipfile.ZipFile(path) as archive:
            arrays = {}
            for member in archive.infolist():
                if not member.filename.endswith(".npy"):
                    raise unreadable(f"it holds '{member.filename}', which is not a .npy array")
                with archive.open(member) as f:
                    arrays[member.filename[:-4]] = _read_member(f, member, unreadable)
            return arrays
    except FileNotFoundError:
        raise error(f"'{path}': no such file") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, UnicodeDecodeError) as err:
        if isinstance(err, error):                     # unreadable()'s own, raised inside the try
            raise
        if isinstance(err, PermissionError):
            raise unreadable(f"it cannot be opened: {err.strerror}") from None
        with open(path, "rb") as f:
            start = f.read(6)
        reason = ("it is a single .npy array (numpy.save); an episode file is an .npz archive of named arrays"
                  if start == b"\x93NUMPY" else
                  "it is not a zip archive, or one cut short" if isinstance(err, zipfile.BadZipFile) else
                  f"the archive is damaged or cut short: {type(err).__name__}: {err}")
        raise unreadable(reason) from None


def _read_member(f, member, unreadable):
    """One .npy member of an archive, its header checked before its data is read."""
    version = np.lib.format.read_magic(f)
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    if version not in readers:
        raise unreadable(f"'{member.filename}' has .npy version {version}; expected 1.0 or 2.0")
    shape, fortran, dtype = readers[version](f)
    if dtype.hasobject:
        raise unreadable(f"'{member.filename}' holds Python objects (a pickle), which are never loaded")
    claimed = math.prod(shape) * dtype.itemsize
    if claimed > member.file_size:
        raise unreadable(f"'{member.filename}' declares shape {shape} of {dtype} ({claimed:,} bytes), "
                         f"but the archive holds {member.file_size:,} bytes for it")
    if claimed > machine_memory():
        raise unreadable(f"'{member.filename}' would need {claimed / 2**30:.1f} GiB, more than this "
                         f"machine's memory ({machine_memory() / 2**30:.1f} GiB)")
    # Read straight into the array's own memory: one copy of the data, not two.
    array = np.empty(shape[::-1] if fortran else shape, dtype=dtype)
    got = f.readinto(memoryview(array.reshape(-1)).cast("B")) if claimed else 0
    if got != claimed:
        raise unreadable(f"'{member.filename}' is cut short: {got:,} of {claimed:,} bytes")
    return array.T if fortran else array


def machine_memory():
    """The machine's physical memory in bytes (a large number where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 50


def load(path):
    """Read and validate an episode file; returns a dict with `meta` as a dict."""
    data = read_npz(path)
    try:
        return validate(data)
    except DatasetError as err:
        raise DatasetError(f"'{path}': {err}") from None


# ---- 3. What a file's meta says -----------------------------------------------------------------
# `meta` is free-form and optional: whatever JSON object the file's writer chose. Readers take from
# it only through meta_text, meta_param and sims.made_by, which check the form of what they take: a label or a picture's
# radius falls back to a default, and what a computation needs is refused naming meta.

def meta_text(meta, key, default):
    """meta[key] if meta holds it as text, else `default` (a title, a label)."""
    value = meta.get(key) if isinstance(meta, dict) else None
    return value if isinstance(value, str) else default


def meta_param(meta, name, default=None):
    """The simulator parameter meta["params"][name] if it is a finite number > 0, else `default`."""
    params = meta.get("params") if isinstance(meta, dict) else None
    value = params.get(name) if isinstance(params, dict) else None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    return value if ok else default
