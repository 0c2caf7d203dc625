"""The run store: folders, manifests, locks and completeness checks.

Layout under the runs root (``--out`` of ``cdhssrl experiment run``)::

    runs/<method>-<benchmark>[-task]-seed<k>-<run_id>/
        run.json        the manifest (command, config, seed, commit, code version, host,
                        start, end, wall time, attempts with their errors, evaluations)
        job.json        what the worker was asked to do
        .lock           held (flock) by the worker writing this folder
        log.txt         the worker's stdout and stderr
        train/          cdhssrl.training.train's run folder (last.pt, best.pt, results.json, ...)
        eval/<eval_id>/ metrics.json, metrics.md, episodes.npz, done.json

``run_id`` hashes the resolved training configuration and the code version. An
evaluation counts only when its ``done.json`` (written last) is present and the SHA-256 of
its ``metrics.json`` and ``episodes.npz`` match the digests it records: a folder killed
half-way or altered afterwards is redone by the executor and never aggregated.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import socket
import subprocess
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._io import atomic_write_json

__all__ = ["MANIFEST", "RunLock", "RunBusy", "code_version", "eval_complete", "file_sha256", "mark_eval_done",
           "read_json", "read_manifest", "run_dir", "utc_now"]

MANIFEST = "run.json"
FORMAT = "cdhssrl-experiment-run"
#: Environment variable pinning the code version (a cluster install without git).
CODE_VERSION_ENV = "CDHSSRL_CODE_VERSION"


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def run_dir(root: str | Path, plan: Any) -> Path:
    return Path(root) / "runs" / plan.dirname()


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_json(path: str | Path) -> dict[str, Any] | None:
    """A JSON object from ``path``, or None when it is missing, unreadable or not an object."""
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return d if isinstance(d, dict) else None


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The run's manifest, or None when it is missing or corrupt."""
    d = read_json(Path(folder) / MANIFEST)
    if d is None or d.get("format") != FORMAT or not isinstance(d.get("run_id"), str):
        return None
    return d


# ---------------------------------------------------------------------- code version
def _git(args: list[str], cwd: Path) -> str | None:
    try:
        r = subprocess.run(["git", *args], cwd=cwd, capture_output=True, timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.decode("utf-8", "replace") if r.returncode == 0 else None


def code_version(override: str | None = None) -> str:
    """The code version runs are keyed by.

    ``override``, else ``$CDHSSRL_CODE_VERSION``, else the git commit of the source tree,
    with ``+dirty.<hash>`` when tracked or untracked files under ``python/``, ``cpp/``,
    ``bindings/`` or ``cmake/`` differ from it (the hash covers the diff and the untracked
    files, so two different dirty trees do not share runs); else the package version.
    """
    if override:
        return str(override)
    env = os.environ.get(CODE_VERSION_ENV)
    if env:
        return env
    src = Path(__file__).resolve().parent
    top = _git(["rev-parse", "--show-toplevel"], src)
    commit = _git(["rev-parse", "HEAD"], src)
    if top is None or commit is None:
        from .. import __version__

        return f"cdhssrl-{__version__}"
    top_p, commit = Path(top.strip()), commit.strip()
    paths = ["python", "cpp", "bindings", "cmake", "CMakeLists.txt"]
    diff = _git(["diff", "HEAD", "--", *paths], top_p) or ""
    untracked = (_git(["ls-files", "--others", "--exclude-standard", "--", *paths], top_p) or "").split()
    if not diff and not untracked:
        return commit
    h = hashlib.sha256(diff.encode("utf-8"))
    for name in sorted(untracked):
        h.update(name.encode("utf-8") + b"\0")
        try:
            h.update((top_p / name).read_bytes())
        except OSError:
            pass
    return f"{commit}+dirty.{h.hexdigest()[:10]}"


def commit_of(version: str) -> str:
    """The commit part of a code version (the version itself when it has none)."""
    return version.split("+", 1)[0]


# ---------------------------------------------------------------------- locks
class RunBusy(RuntimeError):
    """Another process holds the run folder's lock."""


class RunLock:
    """An exclusive ``flock`` on ``<run>/.lock`` (released when the holder exits, even by
    SIGKILL, so a dead worker never blocks its run). Local file systems only: on NFS use
    one machine per runs root, or the Ray executor's single scheduler."""

    def __init__(self, folder: str | Path) -> None:
        self.path = Path(folder) / ".lock"
        self.fd: int | None = None

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                holder = ""
                try:
                    holder = self.path.read_text(encoding="utf-8").strip()
                except OSError:
                    pass
                raise RunBusy(f"{self.path.parent}: locked by another worker ({holder or 'unknown'})") from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()} since {utc_now()}\n".encode())
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def is_locked(folder: str | Path) -> bool:
    """Whether a live process holds the folder's lock."""
    try:
        RunLock(folder).acquire().release()
    except RunBusy:
        return True
    return False


# ---------------------------------------------------------------------- evaluations
EVAL_FILES = ("metrics.json", "episodes.npz")


def mark_eval_done(folder: str | Path, plan: Mapping[str, Any]) -> Path:
    """Writes ``done.json`` (the evaluation plan and its files' digests), last."""
    folder = Path(folder)
    digests = {name: file_sha256(folder / name) for name in EVAL_FILES}
    return atomic_write_json(folder / "done.json", {"plan": dict(plan), "sha256": digests, "end": utc_now()})


def eval_complete(folder: str | Path, eval_id: str | None = None) -> bool:
    """Whether an evaluation folder is complete and intact (see the module docstring)."""
    folder = Path(folder)
    done = read_json(folder / "done.json")
    if done is None or not isinstance(done.get("sha256"), dict):
        return False
    if eval_id is not None and (done.get("plan") or {}).get("eval_id") != eval_id:
        return False
    for name in EVAL_FILES:
        p = folder / name
        if not p.is_file() or done["sha256"].get(name) != file_sha256(p):
            return False
    return read_json(folder / "metrics.json") is not None


def eval_metrics(folder: str | Path) -> dict[str, Any] | None:
    """The ``metrics`` of a complete evaluation folder (None otherwise)."""
    if not eval_complete(folder):
        return None
    d = read_json(Path(folder) / "metrics.json")
    return None if d is None else d.get("metrics")
