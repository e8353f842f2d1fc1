"""One process at a time per run: a lock file beside the run's result file.

``RESULTS_DIR/runs/X.lock`` is created with ``O_CREAT | O_EXCL`` (atomic on a
local file system and on NFSv3+), so of several processes that start the same
run (``make -j``, several ``tmmoe runs``, several machines sharing the results
directory) exactly one trains it. The file holds the holder's host, pid and
a heartbeat time that a background thread refreshes every
``HEARTBEAT_S`` seconds; its modification time is refreshed with it.

A lock is *stale*, and is taken over, when its heartbeat is older than
``STALE_AFTER_S`` seconds (the holder's machine died or lost the shared
directory), or at once when its holder is a process of this host that no
longer exists (killed). Taking over is itself serialised by a second
``O_EXCL`` file (``X.lock.takeover``), so two processes that both find a
stale lock do not both take it. The new holder resumes the run from its
checkpoint in ``X.partial/``.

    with RunLock(files.lock) as held:
        if held: ...   # train

Clocks: staleness compares the heartbeat with this machine's clock, so the
machines sharing a results directory must keep their clocks within a few
seconds of each other (NTP); ``STALE_AFTER_S`` is much larger than that.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import threading
import time
import uuid
from pathlib import Path

from replication import io

HEARTBEAT_S = 10.0
STALE_AFTER_S = 120.0
POLL_S = 2.0


def _now() -> float:
    return time.time()


def read_holder(path: str | Path) -> dict | None:
    """The lock's content ``{"host", "pid", "token", "started", "heartbeat"}``, or ``None`` if there is no lock.

    A lock being written (empty or half-written content) reads as a fresh
    holder of unknown identity; its heartbeat is the file's modification time.
    """
    path = Path(path)
    try:
        mtime = path.stat().st_mtime
        text = path.read_text()
    except FileNotFoundError:
        return None
    try:
        holder = json.loads(text)
        if not isinstance(holder, dict):
            raise ValueError
    except ValueError:
        holder = {"host": None, "pid": None, "token": None, "started": mtime}
    holder["heartbeat"] = max(float(holder.get("heartbeat") or 0.0), mtime)
    return holder


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_stale(holder: dict, stale_after: float = STALE_AFTER_S, now: float | None = None) -> bool:
    """Whether a lock with content ``holder`` may be taken over."""
    now = _now() if now is None else now
    if holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int) \
            and holder["pid"] != os.getpid() and not _pid_alive(holder["pid"]):
        return True
    return now - float(holder["heartbeat"]) > stale_after


def is_held(path: str | Path, stale_after: float = STALE_AFTER_S) -> bool:
    """Whether the run of lock file ``path`` is running now (a lock that is not stale)."""
    holder = read_holder(path)
    return holder is not None and not is_stale(holder, stale_after)


def describe(holder: dict | None) -> str:
    if holder is None:
        return "nobody"
    return f"{holder.get('host') or '?'} pid {holder.get('pid') or '?'}"


class RunLock:
    """The lock of one run (a context manager; see the module docstring).

    Args:
        path: the lock file, ``RunFiles.lock``.
        wait: if the run is locked by a live holder, wait until it is
            released (or goes stale) instead of giving up at once.
        heartbeat: seconds between heartbeats.
        stale_after: age of the last heartbeat after which a lock is stale.

    ``__enter__`` returns ``True`` if this process holds the lock, ``False``
    if another live process does (only with ``wait=False``). After a wait the
    holder may have finished the run: check the result file again.
    """

    def __init__(self, path: str | Path, wait: bool = True, heartbeat: float = HEARTBEAT_S,
                 stale_after: float = STALE_AFTER_S, poll: float = POLL_S):
        self.path = Path(path)
        self.wait = wait
        self.heartbeat = heartbeat
        self.stale_after = stale_after
        self.poll = poll
        self.token = uuid.uuid4().hex
        self.held = False
        self.waited = False
        self.lost = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._made_dirs: list[Path] = []

    # -- acquiring ---------------------------------------------------------
    def _content(self, started: float) -> str:
        return json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": self.token,
                           "started": round(started, 3), "heartbeat": round(_now(), 3)}, sort_keys=True)

    def _create(self) -> bool:
        missing = [d for d in (self.path.parent, *self.path.parent.parents) if not d.exists()][::-1]
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            io.remove_created_dirs(missing)
            raise io.fs_error(exc, self.path.parent, "create the directory") from None
        self._made_dirs = self._made_dirs or missing  # removed again on release if left empty
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        self._started = _now()
        with os.fdopen(fd, "w") as fh:
            fh.write(self._content(self._started))
            fh.flush()
            os.fsync(fh.fileno())
        return True

    def _take_over(self, seen: dict) -> bool:
        """Remove the stale lock ``seen`` (if it is still the same one) and create ours."""
        guard = self.path.with_name(self.path.name + ".takeover")
        try:
            fd = os.open(guard, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            # another process is taking over; a guard left by a process that died in this short
            # step is removed once it is as old as a stale lock
            try:
                if _now() - guard.stat().st_mtime > self.stale_after:
                    guard.unlink()
            except FileNotFoundError:
                pass
            return False
        os.close(fd)
        try:
            now = read_holder(self.path)
            if now is not None and now.get("token") == seen.get("token") and is_stale(now, self.stale_after):
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass
            return self._create()
        finally:
            guard.unlink()

    def acquire(self) -> bool:
        while True:
            if self._create():
                break
            holder = read_holder(self.path)
            if holder is None:
                continue                      # released between our two looks: try again
            if is_stale(holder, self.stale_after):
                if self._take_over(holder):
                    break
                continue
            if not self.wait:
                return False
            if not self.waited:
                print(f"{self.path.stem}: held by {describe(holder)}; waiting for it", flush=True)
            self.waited = True
            time.sleep(self.poll)
        self.held = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat {self.path.name}", daemon=True)
        self._thread.start()
        return True

    # -- holding -----------------------------------------------------------
    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat):
            try:
                holder = read_holder(self.path)
                if holder is None or holder.get("token") not in (self.token, None):
                    self.lost = True          # taken over (we were stale): stop refreshing it
                    return
                with open(self.path, "r+") as fh:
                    fh.write(self._content(self._started))
                    fh.truncate()
                os.utime(self.path)
            except OSError as exc:
                if exc.errno not in (errno.ENOENT, errno.ESTALE):
                    raise

    def release(self) -> None:
        if not self.held:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        holder = read_holder(self.path)
        if holder is not None and holder.get("token") == self.token:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
        io.remove_created_dirs(self._made_dirs)  # a failed run leaves no directory of its own behind
        self.held = False

    def __enter__(self) -> bool:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def run_unless_done(out: str | Path, label: str, work, wait: bool = True) -> str:
    """Run ``work()`` for the run whose result file is ``out``, unless it is done or running elsewhere.

    Returns ``"done"`` (the result existed, possibly after waiting for
    another holder), ``"locked"`` (another live process holds the run and
    ``wait`` is false) or ``"ran"``.
    """
    from replication.scheduling.plan import RunFiles

    files = RunFiles.of(out)
    if files.result.exists():
        print(f"{label} {files.result.stem}: done already ({files.result})", flush=True)
        return "done"
    with RunLock(files.lock, wait=wait) as held:
        if not held:
            print(f"{label} {files.result.stem}: running elsewhere ({describe(read_holder(files.lock))}), "
                  "skipped", flush=True)
            return "locked"
        if files.result.exists():        # the holder we waited for finished it
            print(f"{label} {files.result.stem}: done by another process ({files.result})", flush=True)
            return "done"
        work()
    return "ran"


EXIT_DONE_ELSEWHERE = 3   # --if-locked skip: the run was done already (not by this process)
EXIT_LOCKED = 75          # --if-locked skip: another live process holds the run (EX_TEMPFAIL)


def add_argument(parser) -> None:
    """``--if-locked wait|skip`` for the commands that take a run's lock."""
    parser.add_argument("--if-locked", choices=("wait", "skip"), default="wait",
                        help="if another process holds the run: wait for it (default; what make needs, "
                             "exit 0 once the run is done) or skip it (what `tmmoe runs` uses: exit 0 if this "
                             f"process made the run, {EXIT_DONE_ELSEWHERE} if it was done already, "
                             f"{EXIT_LOCKED} if another process holds it)")


def exit_code(outcome: str, if_locked: str) -> int:
    """The exit code of a command that called :func:`run_unless_done` (see :func:`add_argument`)."""
    if if_locked == "wait" or outcome == "ran":
        return 0
    return EXIT_LOCKED if outcome == "locked" else EXIT_DONE_ELSEWHERE
