"""One process at a time per run: a lock file beside the run directory, with its owner in it.

Several processes may share one run root: two ``workbench run`` commands, two ``validate``
commands, the Dask workers of one or more clients, on one machine or on several that mount the
same storage. The runner holds ``.<solver>-<key>.lock`` while it builds a run, so the same run is
never computed twice at once: a second process waits for the lock, then finds the run complete and
reuses it.

How the lock is made. The owner (host, boot id, pid, the process's start time, a random token)
is written to a file under a unique name, which is then hard-linked to the lock's name:
``os.link`` fails when the name exists, atomically on a local file system and on NFS, and the lock
never exists half-written. While it holds the lock, the owner touches the file every
``HEARTBEAT_S`` seconds.

A lock whose owner is dead is taken over (and the runner discards the owner's staging folder):

- owner on this host (same host name and boot id): dead when its pid is gone, or belongs to a
  process started at another time (the pid was reused);
- owner on another host, whose pids this one cannot see: dead when the heartbeat has not moved
  for ``STALE_AFTER_S`` seconds of the waiter's own clock (the two hosts' clocks are never
  compared). A process on another host that is frozen that long (SIGSTOP) is taken for dead.

Breaking a stale lock takes a second lock, ``.lock.break``, and removes the lock only if it still
holds the dead owner's token, so two waiters never both break it, nor does one remove a lock that
another waiter has just taken.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import threading
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

HEARTBEAT_S = 10.0
#: a lock of another host whose heartbeat stood still this long is taken for dead
STALE_AFTER_S = 90.0
POLL_S = 0.5


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def process_start(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (/proc/PID/stat field 22), None if gone
    (or a zombie).

    Our own reader, not psutil's ``create_time`` (measured 127 against 157 us a call): the lock files
    of running processes hold this integer, and psutil's float of seconds since the epoch would
    make a lock written by the previous version look like another process's, and be broken."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return None
    except OSError:  # no /proc: say "alive" when the pid exists at all
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass
        return "?"
    # the command name (field 2) is in parentheses and may hold spaces: split after the last ')'
    fields = text[text.rfind(")") + 2:].split()
    if fields[0] in ("Z", "X"):  # killed, not yet reaped by its parent: as good as gone
        return None
    return fields[19]


@dataclass(frozen=True)
class LockOwner:
    host: str
    boot_id: str
    pid: int
    started: str
    token: str
    since: str
    label: str = ""

    @classmethod
    def me(cls, label: str = "") -> "LockOwner":
        pid = os.getpid()
        return cls(platform.node(), _boot_id(), pid, process_start(pid) or "?", uuid.uuid4().hex,
                   _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), label)

    def text(self) -> str:
        return json.dumps(asdict(self), sort_keys=True) + "\n"

    @classmethod
    def parse(cls, text: str) -> "LockOwner | None":
        try:
            return cls(**json.loads(text))
        except (ValueError, TypeError):
            return None

    def on_this_host(self) -> bool:
        return self.host == platform.node() and self.boot_id == _boot_id()

    def alive_here(self) -> bool:
        """For an owner on this host: is that very process still running?"""
        now = process_start(self.pid)
        return now is not None and (now == self.started or "?" in (now, self.started))

    def describe(self) -> str:
        return f"{self.host} pid {self.pid} (since {self.since})"


class RunLock:
    """``with RunLock(path):`` waits for the lock, takes over a dead owner's, holds it till the end.

    After acquiring: ``waited_for`` is the live owner it waited for (None if it did not wait),
    ``taken_over`` the dead owner whose lock it took (None if none).
    """

    def __init__(self, path: Path, label: str = "", on_wait: Callable[[LockOwner | None], None] | None = None,
                 heartbeat: float | None = None, stale_after: float | None = None, poll: float | None = None):
        self.path = Path(path)
        self.label = label
        self.on_wait = on_wait
        self.heartbeat = HEARTBEAT_S if heartbeat is None else heartbeat
        self.stale_after = STALE_AFTER_S if stale_after is None else stale_after
        self.poll = POLL_S if poll is None else poll
        self.owner: LockOwner | None = None
        self.waited_for: LockOwner | None = None
        self.taken_over: LockOwner | None = None
        self._stop = threading.Event()
        self._beat: threading.Thread | None = None
        #: content -> (mtime_ns last seen, monotonic time it was first seen at that mtime)
        self._seen: dict[str, tuple[int, float]] = {}

    # ------------------------------------------------------------------------------------------

    def acquire(self, timeout: float | None = None) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = LockOwner.me(self.label)
        t0 = time.monotonic()
        while True:
            if _link_new(self.path, me.text()):
                self.owner = me
                self._start_heartbeat()
                return
            held = _read(self.path)
            if held is None:  # released between our try and our look: try again at once
                continue
            content, mtime = held
            owner = LockOwner.parse(content)
            if self._dead(content, owner, mtime):
                if self._break(content):
                    self.taken_over = owner or self.taken_over
                continue
            if self.waited_for is None:
                self.waited_for = owner or LockOwner("?", "", -1, "", "", "?")
                if self.on_wait is not None:
                    self.on_wait(owner)
            if timeout is not None and time.monotonic() - t0 > timeout:
                raise TimeoutError(f"lock {self.path} is held by {owner.describe() if owner else 'an unknown owner'}")
            time.sleep(self.poll)

    def release(self) -> None:
        self._stop.set()
        if self._beat is not None:
            self._beat.join()
            self._beat = None
        if self.owner is None:
            return
        held = _read(self.path)
        if held is not None and held[0] == self.owner.text():
            self.path.unlink(missing_ok=True)
        self.owner = None

    def __enter__(self) -> "RunLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    # ------------------------------------------------------------------------------------------

    def _dead(self, content: str, owner: LockOwner | None, mtime_ns: int) -> bool:
        if owner is not None and owner.on_this_host():
            return not owner.alive_here()
        # another host's (or an unreadable) lock: dead once its heartbeat stands still long enough
        now = time.monotonic()
        last = self._seen.get(content)
        if last is None or last[0] != mtime_ns:
            self._seen[content] = (mtime_ns, now)
            return False
        return now - last[1] >= self.stale_after

    def _break(self, dead_content: str) -> bool:
        """Remove the lock if it still holds ``dead_content``; True when this call removed it."""
        breaker = self.path.with_name(self.path.name + ".break")
        me = LockOwner.me(self.label)
        if not _link_new(breaker, me.text()):
            held = _read(breaker)
            if held is not None:
                b_owner = LockOwner.parse(held[0])
                if self._dead(held[0], b_owner, held[1]):  # a breaker that died breaking
                    _unlink_if(breaker, held[0])
            return False
        try:
            held = _read(self.path)
            if held is None or held[0] != dead_content:
                return False
            self.path.unlink(missing_ok=True)
            return True
        finally:
            _unlink_if(breaker, me.text())

    def _start_heartbeat(self) -> None:
        self._stop.clear()
        mine = self.owner.text()

        def beat() -> None:
            while not self._stop.wait(self.heartbeat):
                held = _read(self.path)
                if held is None or held[0] != mine:
                    return  # broken by a waiter that took us for dead: nothing left to keep alive
                try:
                    os.utime(self.path)
                except OSError:
                    return

        self._beat = threading.Thread(target=beat, name=f"lock heartbeat {self.path.name}", daemon=True)
        self._beat.start()


def _link_new(path: Path, text: str) -> bool:
    """Create ``path`` holding ``text``, atomically; False when it exists already."""
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(text, encoding="utf-8")
    try:
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    except OSError:
        # NFS may report an error for a link that was made: the link count tells
        return tmp.stat().st_nlink == 2
    finally:
        tmp.unlink(missing_ok=True)


def _read(path: Path) -> tuple[str, int] | None:
    """(content, mtime in ns) of the lock file, None when it does not exist."""
    try:
        with open(path, encoding="utf-8") as fh:
            stat = os.fstat(fh.fileno())
            return fh.read(), stat.st_mtime_ns
    except FileNotFoundError:
        return None


def _unlink_if(path: Path, content: str) -> None:
    held = _read(path)
    if held is not None and held[0] == content:
        path.unlink(missing_ok=True)


def lock_path(run_dir: Path) -> Path:
    """The lock of a run directory ``<solver>-<key>``: ``.<solver>-<key>.lock`` beside it."""
    return run_dir.with_name(f".{run_dir.name}.lock")


__all__ = ["RunLock", "LockOwner", "lock_path", "HEARTBEAT_S", "STALE_AFTER_S"]
