"""What a command may write and remove: one home for the rules every writing command follows.

* **Where an output may go** (:func:`check_output_path`): never the current directory, the home
  directory or ``/`` nor a directory holding one of them; never the installed spaformer package,
  an input dataset or checkpoint, nor a directory that holds one or lies inside one; never a
  source folder of the command (e.g. an importer's mesh root) nor a directory holding it.
* **What ``--overwrite`` may remove** (:func:`remove_owned_dir`, :func:`owns`): only a directory
  the command can prove it wrote, i.e. one holding the marker file ``.spaformer-output.json`` of
  that kind of output (written by :func:`write_marker` when the output is made), and holding
  nothing but the names that kind of output has. Outputs written before the marker existed are
  recognised by those names alone plus their main file (``Kind.legacy_file``). Anything else in
  the directory (a user's file, a dataset) makes the removal fail with the name of what is there.
* **Bounded parallelism** (:func:`check_parallelism`): at most ``PARALLEL_PER_CORE`` (4) worker
  processes or threads per CPU core for any ``--workers`` / ``threads`` / ``num_workers``.
* **Bounded sizes**: at most ``MAX_POINTS_PER_PART`` points per part (:func:`check_points_per_part`);
  a ``.npy`` whose header claims more than the file holds is refused (:func:`check_npy_size`); seeds
  are 0 .. ``MAX_SEED`` (:func:`check_seed`).
* **Saying what a path is** (:func:`what_is`, :func:`not_a_file`, :func:`not_a_dir`): an input that
  exists but is a directory, a FIFO or a device is reported as such, never as "missing".
* **One writer at a time** (:class:`DirLock`): an advisory ``flock`` on ``<dir>/.spaformer.lock``
  held while a command writes a run or report directory; a second writer fails at once with a
  one-line error instead of interleaving files.

This module imports nothing of spaformer, so every layer (data importers, the engine, the CLI)
uses it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path

MARKER = ".spaformer-output.json"
LOCK = ".spaformer.lock"
MARKER_FORMAT = "spaformer-output"


class UnsafeOutputError(ValueError):
    """An output path would overwrite, contain or sit inside something the command must not touch."""


class OutputInUseError(OSError):
    """Another process holds the output directory's lock."""


@dataclass(frozen=True)
class Kind:
    """A kind of output directory: the top-level names it may hold (glob patterns; the marker and
    the lock are always allowed) and the file that identifies one written before markers existed."""

    name: str
    entries: tuple[str, ...]
    legacy_file: str | None = None
    legacy_format: str | None = None  # the "format" that legacy_file (JSON) must name, if any


RUN_DIR = Kind("train-run", ("config.yaml", "config.yaml.tmp", "checkpoints", "metrics.csv", "metrics.csv.tmp",
                             "curves.png", "curves.tmp.png", "tensorboard", "eval"), legacy_file="config.yaml")
REPORT_DIR = Kind("evaluation-report", ("metrics.md", "metrics.json", ".metrics.*.tmp", "renders", "poses.json"),
                  legacy_file="metrics.json")
ASSEMBLY_DIR = Kind("assembly", ("poses.json", "assembled.ply", "assembled.glb", "assembled.png", "steps.png",
                                 "viewer.html", "parts"), legacy_file="poses.json")
# A dataset holds no marker (it would change the dataset's content hash): its meta.json is its proof.
DATASET_DIR = Kind("dataset", ("meta.json", "shapes.json", "*.npy", "splits", "orders", "import_report.json",
                               "report.json"), legacy_file="meta.json", legacy_format="spaformer-assembly")


def _resolved(p: str | os.PathLike) -> Path:
    return Path(p).expanduser().resolve()


def _is_or_holds(out: Path, other: Path) -> bool:
    return out == other or out in other.parents


def package_dir() -> Path:
    """The directory of the installed spaformer package (outputs never go in, at or above it)."""
    return Path(__file__).resolve().parent


def check_output_path(
    out: str | os.PathLike,
    flag: str,
    inputs: Iterable[str | os.PathLike | None] = (),
    sources: Iterable[str | os.PathLike | None] = (),
) -> None:
    """Refuse an output location by the rules of the module docstring; UnsafeOutputError names the
    flag, the output and what it would overwrite. ``inputs``: datasets and checkpoints (the output may
    not be, hold or sit inside one); ``sources``: folders the command reads whose subfolders may hold
    outputs (the output may not be or hold one). Inputs that are not paths on disk are skipped."""
    o = _resolved(out)
    never_held = [(Path.cwd().resolve(), "the current directory"), (Path(o.anchor), "the filesystem root")]
    with contextlib.suppress(RuntimeError, KeyError):  # no home directory known
        never_held.append((Path.home().resolve(), "your home directory"))
    never_held += [(_resolved(s), f"the input {s}") for s in sources if s is not None and Path(s).exists()]
    for p, what in never_held:
        if _is_or_holds(o, p):
            raise UnsafeOutputError(f"{flag} {out}: writing there would delete {what} (it is or holds it); "
                                    f"choose another output directory")
    never_near = [(package_dir(), "the installed spaformer package")]
    never_near += [(_resolved(i), f"the input {i}") for i in inputs if i is not None and Path(i).exists()]
    for p, what in never_near:
        if _is_or_holds(o, p):
            raise UnsafeOutputError(f"{flag} {out}: writing there would delete {what} (it is or holds it); "
                                    f"choose another output directory")
        if p in o.parents:
            raise UnsafeOutputError(f"{flag} {out}: lies inside {what}; outputs are never written into an "
                                    f"input; choose another output directory")


def write_marker(d: str | os.PathLike, kind: Kind, command: str) -> None:
    """Record in ``d`` that ``command`` made it as an output of ``kind`` (what :func:`owns` checks)."""
    path = Path(d) / MARKER
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({"format": MARKER_FORMAT, "kind": kind.name, "command": command}) + "\n")
    os.replace(tmp, path)


def _marker_kind(d: Path) -> str | None:
    try:
        meta = json.loads((d / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return meta.get("kind") if isinstance(meta, dict) and meta.get("format") == MARKER_FORMAT else None


def foreign_entries(d: str | os.PathLike, kind: Kind) -> list[str]:
    """The top-level names in ``d`` that an output of ``kind`` never has (sorted)."""
    allowed = (*kind.entries, MARKER, MARKER + ".tmp", LOCK)
    return sorted(e.name for e in Path(d).iterdir() if not any(fnmatch(e.name, pat) for pat in allowed))


def owns(d: str | os.PathLike, kind: Kind) -> bool:
    """Whether ``d`` is provably an output of ``kind``: a real directory with that kind's marker (or,
    written before markers, its ``legacy_file``) and nothing but that kind's names."""
    p = Path(d)
    if p.is_symlink() or not p.is_dir():
        return False
    marked = _marker_kind(p) == kind.name
    legacy = not (p / MARKER).exists() and kind.legacy_file is not None and (p / kind.legacy_file).is_file()
    if legacy and kind.legacy_format is not None:
        try:
            legacy = json.loads((p / kind.legacy_file).read_text()).get("format") == kind.legacy_format
        except (OSError, ValueError, AttributeError):
            legacy = False
    return (marked or legacy) and not foreign_entries(p, kind)


def why_not_owned(d: str | os.PathLike, kind: Kind) -> str:
    """Why :func:`owns` is false for ``d``, as a phrase for an error message."""
    p = Path(d)
    if p.is_symlink():
        return "it is a symbolic link"
    if not p.is_dir():
        return "it is not a directory"
    extra = foreign_entries(p, kind)
    if extra:
        shown = ", ".join(extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
        return f"it holds {shown}, which a spaformer {kind.name} directory never has"
    return f"it has no {MARKER} of a {kind.name} (spaformer did not make it)"


def remove_owned_dir(d: str | os.PathLike, kind: Kind, flag: str = "--overwrite") -> None:
    """Delete ``d`` if :func:`owns` proves it an output of ``kind``; else UnsafeOutputError saying why."""
    p = Path(d)
    if not owns(p, kind):
        raise UnsafeOutputError(f"{flag}: refusing to delete {p}: {why_not_owned(p, kind)}; delete it yourself "
                                f"or choose another output directory")
    shutil.rmtree(p)


def check_replaceable(out: str | os.PathLike, kind: Kind, flag: str = "--out") -> None:
    """Refuse to replace an existing ``out`` that is not empty and not provably an output of ``kind``."""
    p = Path(out)
    if (p.exists() or p.is_symlink()) and not is_empty_dir(p) and not owns(p, kind):
        raise UnsafeOutputError(f"{flag} {out}: refusing to replace it: {why_not_owned(p, kind)}; choose a new or "
                                f"empty directory")


def fresh_temporary(out: str | os.PathLike, kind: Kind) -> Path:
    """``<out>.tmp``, made empty: a leftover of an interrupted write of ours is removed; anything
    else of that name is refused (it is not ours to delete)."""
    tmp = Path(out).with_name(Path(out).name + ".tmp")
    if tmp.exists() or tmp.is_symlink():
        if not (owns(tmp, kind) or is_empty_dir(tmp) or (tmp.is_dir() and not tmp.is_symlink()
                                                         and not foreign_entries(tmp, kind))):
            raise UnsafeOutputError(f"{tmp}: is in the way of the output's temporary directory and was not "
                                    f"written by spaformer ({why_not_owned(tmp, kind)}); move it away")
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    return tmp


def publish(tmp: Path, out: Path, kind: Kind, command: str | None, flag: str = "--out") -> None:
    """Mark the finished ``tmp`` as ``command``'s output (None: no marker, e.g. a dataset) and put it
    in place of ``out`` as a whole (one rename; an old ``out``, checked with :func:`check_replaceable`,
    is moved aside and deleted)."""
    if command is not None:
        write_marker(tmp, kind, command)
    check_replaceable(out, kind, flag)
    if out.exists() or out.is_symlink():
        old = out.with_name(out.name + ".old")
        if old.exists():
            check_replaceable(old, kind, flag)
            shutil.rmtree(old)
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old)
    else:
        os.replace(tmp, out)


def is_empty_dir(d: str | os.PathLike) -> bool:
    p = Path(d)
    return p.is_dir() and not p.is_symlink() and not any(p.iterdir())


PARALLEL_PER_CORE = 4  # threads or processes per CPU core a command may be asked for


def cpu_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def check_parallelism(value: int, flag: str) -> int:
    """Refuse more threads or processes than ``PARALLEL_PER_CORE`` x the CPU cores (they would only
    exhaust memory or the OpenMP runtime); ValueError naming the flag. Returns ``value``."""
    limit = PARALLEL_PER_CORE * cpu_cores()
    if value > limit:
        raise ValueError(f"{flag} {value}: more than {PARALLEL_PER_CORE} per CPU core of this machine "
                         f"({cpu_cores()} cores); use at most {limit}")
    return value


MAX_POINTS_PER_PART = 100_000  # the paper samples 1,000; 20 parts x 100,000 x 3 float32 is 24 MB


def check_points_per_part(n: int, where: str) -> int:
    """Refuse a points-per-part count above ``MAX_POINTS_PER_PART`` before anything is sampled;
    ValueError naming ``where`` (a flag or a file and key). Returns ``n``."""
    if n > MAX_POINTS_PER_PART:
        raise ValueError(f"{where} {n}: more than {MAX_POINTS_PER_PART:,} points per part (the paper uses 1,000)")
    return n


MAX_SEED = 2**32 - 1  # every generator spaformer seeds (numpy, torch, random) takes 0 .. 2**32 - 1


def check_seed(value: int, where: str) -> int:
    """Refuse a seed outside 0 .. ``MAX_SEED``; ValueError naming ``where`` (a flag or config key)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ValueError(f"{where}: a seed must be an integer from 0 to {MAX_SEED}, got {value!r}")
    return value


def what_is(path: str | os.PathLike) -> str:
    """What is at ``path``, in words: ``"does not exist"``, ``"is a broken symbolic link"``, ``"is a
    directory"``, ``"is a FIFO (named pipe)"``, ``"is a character device"``, ``"is a block device"``,
    ``"is a socket"`` or ``"is a regular file"``. Only ``stat`` is used (opening a FIFO would block)."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):  # NotADirectoryError: a parent is a file, FIFO, ...
        return "is a broken symbolic link" if os.path.islink(path) else "does not exist"
    except OSError as e:
        return f"cannot be examined ({e.strerror or e})"
    for test, words in ((stat.S_ISREG, "is a regular file"), (stat.S_ISDIR, "is a directory"),
                        (stat.S_ISFIFO, "is a FIFO (named pipe)"), (stat.S_ISCHR, "is a character device"),
                        (stat.S_ISBLK, "is a block device"), (stat.S_ISSOCK, "is a socket")):
        if test(mode):
            return words
    return "is not a regular file"


def _a(noun: str) -> str:
    """``noun`` with its indefinite article: "a split file", "an order file", "an HDF5 file"."""
    return f"{'an' if noun[0] in 'aeiou' or noun.startswith('HDF') else 'a'} {noun}"


def not_a_file(path: str | os.PathLike, what: str = "file", missing: str | None = None) -> str | None:
    """None when ``path`` is a regular file (or a link to one), else ``"PATH: WHY"`` for an error, e.g.
    ``"data/meta.json: is a directory, not a regular file"`` or ``"x.npy: file does not exist"``
    (``"PATH: MISSING"`` when nothing is there and ``missing`` is given, e.g. ``"level file missing"``)."""
    words = what_is(path)
    if words == "is a regular file":
        return None
    if words == "does not exist" and missing is not None:
        return f"{path}: {missing}"
    if words in ("does not exist", "is a broken symbolic link") or words.startswith("cannot"):
        return f"{path}: {what} {words}"
    return f"{path}: {words}, not {_a(what if what != 'file' else 'regular file')}"


def not_a_dir(path: str | os.PathLike, what: str = "directory") -> str | None:
    """None when ``path`` is a directory (or a link to one), else ``"PATH: not a WHAT (it WHY)"``, e.g.
    ``"x: not a dataset directory (it is a FIFO (named pipe))"``."""
    words = what_is(path)
    if words == "is a directory":
        return None
    return f"{path}: not {_a(what)} (it {words})"


def check_npy_size(path: str | os.PathLike) -> None:
    """Refuse a ``.npy`` file whose header claims more data than the file holds (reading it would
    allocate the claimed size first: MemoryError or swapping). ValueError naming the file and the
    claimed shape; a header that cannot be read is left to ``np.load`` to report."""
    import numpy as np

    p = Path(path)
    try:
        with open(p, "rb") as f:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(f)
            offset = f.tell()
        size = p.stat().st_size
    except (OSError, ValueError):
        return
    if dtype.hasobject:
        return  # a pickle: its readers refuse or unpickle it, they never allocate from the header
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if need > size - offset:
        raise ValueError(f"{p}: its header claims an array of shape {tuple(shape)} ({need:,} bytes) but the file "
                         f"holds {size - offset:,} bytes of data (truncated or forged)")


class DirLock:
    """The advisory lock of one output directory (see the module docstring); a context manager.

    ``DirLock.acquire(d, what)`` creates ``d`` if needed and takes ``<d>/.spaformer.lock`` with a
    non-blocking ``flock`` (released by :meth:`release` or when the process ends, however it ends);
    OutputInUseError names ``what``, ``d`` and the holder's pid when another process holds it.
    """

    def __init__(self, fd: int | None):
        self._fd = fd

    @classmethod
    def beside(cls, d: str | os.PathLike, what: str) -> DirLock:
        """The lock of a directory that is replaced as a whole (a report): ``.<name>.lock`` beside it."""
        p = Path(d)
        return cls.acquire(p, what, p.with_name(f".{p.name}.lock"))

    @classmethod
    def acquire(cls, d: str | os.PathLike, what: str, lock_file: str | os.PathLike | None = None) -> DirLock:
        p = Path(d)
        lock_path = Path(lock_file) if lock_file is not None else p / LOCK
        lock_path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # no flock on this platform (Windows): no lock, as documented
            return cls(None)
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputInUseError(f"{what} {p}: is in use by another spaformer process (pid {holder}); wait for "
                                   f"it to finish or stop it") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return cls(fd)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self) -> DirLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
