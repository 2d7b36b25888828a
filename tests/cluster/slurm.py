"""A real single-node SLURM on localhost, started by a test and always stopped again.

``LocalSlurm`` writes ``/etc/slurm/slurm.conf`` (backing up a file already there), starts munged
(as user munge, its own key and socket), ``slurmctld -c`` (clean state) and ``slurmd -N localhost``,
waits until the node is idle, and on exit cancels every job, stops the three daemons by their own
process ids and restores ``/etc/slurm``. The test is skipped, with the reason, only when the SLURM or
munge binaries are missing or the test does not run as root.

Why these settings (measured on this kind of machine):

- the config lives at ``/etc/slurm/slurm.conf``: the executor plugin's job step drops every
  ``SLURM_*`` variable, ``SLURM_CONF`` included, so a config elsewhere is not found inside a job;
- there is no accounting (no slurmdbd): ``sacct`` fails, so the workflow profile checks job states
  with ``squeue``, which only sees a finished job for ``MinJobAge`` seconds (300 s here).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from types import TracebackType

import pytest

SLURM_CONF = Path("/etc/slurm/slurm.conf")
BINARIES = ("munged", "slurmctld", "slurmd", "sinfo", "squeue", "sbatch", "scancel")
LOCK_FILE = Path("/run/lock/grip-local-slurm.lock")
PARTITION = "debug"
NODE = "localhost"
MARKER = "# written by tests/cluster/slurm.py for a test's local SLURM; removed when it stops"


def unavailable_reason() -> str | None:
    """Why a local SLURM cannot start here (missing binaries, not root), or None when it can."""
    missing = [name for name in BINARIES if shutil.which(name) is None]
    if missing:
        return f"SLURM/munge binaries not found: {', '.join(missing)} (Debian packages slurm-wlm and munge)"
    if os.geteuid() != 0:
        return "a local SLURM needs root (it writes /etc/slurm/slurm.conf and runs slurmd)"
    return None


def node_memory_mb(fraction: float = 0.8) -> int:
    """``fraction`` of this machine's memory in MB: the node's RealMemory (slurmd drains a node that claims more)."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return int(total * fraction / 2**20)


def node_cpus() -> int:
    """The CPUs this process may run on (the node's CPUs)."""
    return len(os.sched_getaffinity(0))


def slurm_conf(state: Path, munge_socket: Path, cpus: int, memory_mb: int) -> str:
    """A minimal slurm.conf: one node and one partition on localhost, no accounting, no cgroups."""
    settings = {
        "ClusterName": "grip-test",
        "SlurmctldHost": NODE,
        "SlurmUser": "root",
        "AuthType": "auth/munge",
        "AuthInfo": f"socket={munge_socket}",
        "ProctrackType": "proctrack/linuxproc",
        "TaskPlugin": "task/none",
        "JobAcctGatherType": "jobacct_gather/none",
        "AccountingStorageType": "accounting_storage/none",
        "SelectType": "select/cons_tres",
        "SelectTypeParameters": "CR_Core_Memory",
        "DefMemPerCPU": "500",
        "MinJobAge": "300",
        "MailProg": "/bin/true",
        "ReturnToService": "2",
        "StateSaveLocation": str(state / "ctld"),
        "SlurmdSpoolDir": str(state / "d"),
        "SlurmctldPidFile": str(state / "slurmctld.pid"),
        "SlurmdPidFile": str(state / "slurmd.pid"),
        "SlurmctldLogFile": str(state / "slurmctld.log"),
        "SlurmdLogFile": str(state / "slurmd.log"),
    }
    lines = [MARKER, *(f"{key}={value}" for key, value in settings.items())]
    lines.append(f"NodeName={NODE} CPUs={cpus} RealMemory={memory_mb} State=UNKNOWN")
    lines.append(f"PartitionName={PARTITION} Nodes={NODE} Default=YES MaxTime=INFINITE State=UP")
    return "\n".join(lines) + "\n"


def squeue_jobs() -> list[dict[str, str]]:
    """Every job slurmctld still remembers (running or finished less than MinJobAge ago): id, name, state, comment."""
    out = subprocess.run(
        ["squeue", "-h", "-t", "all", "-o", "%i|%j|%T|%k"], capture_output=True, text=True, timeout=30, check=True
    )
    keys = ("id", "name", "state", "comment")
    return [dict(zip(keys, line.split("|", 3), strict=True)) for line in out.stdout.splitlines() if line.strip()]


class LocalSlurm:
    """Context manager: a running single-node SLURM (partition ``debug``) for the duration of the block."""

    def __init__(self, start_timeout_s: float = 90.0) -> None:
        self.start_timeout_s = start_timeout_s
        self._root: Path | None = None
        self._daemons: dict[str, subprocess.Popen] = {}
        self._backup: Path | None = None
        self._wrote_conf = False
        self._lock: int | None = None

    def __enter__(self) -> LocalSlurm:
        reason = unavailable_reason()
        if reason:
            pytest.skip(reason)
        self._take_lock()
        try:
            self._start()
        except BaseException:
            self._stop()
            raise
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self._stop()

    @property
    def root(self) -> Path:
        """The cluster's temporary folder (munge key and socket, slurm state, daemon logs)."""
        if self._root is None:
            raise RuntimeError("the local SLURM is not running")
        return self._root

    @property
    def state(self) -> Path:
        """The folder with slurm's state, pid and log files."""
        return self.root / "slurm"

    def logs(self) -> str:
        """The daemons' log files, for a failure message."""
        parts = []
        for path in (self.state / "slurmctld.log", self.state / "slurmd.log", self.root / "munge" / "munged.log"):
            if path.is_file():
                parts.append(f"== {path.name}\n{path.read_text(errors='replace')[-4000:]}")
        return "\n".join(parts)

    def _take_lock(self) -> None:
        """One local SLURM per machine at a time: /etc/slurm and the daemons' ports are shared."""
        self._lock = os.open(LOCK_FILE, os.O_CREAT | os.O_RDWR, 0o644)
        fcntl.flock(self._lock, fcntl.LOCK_EX)

    def _start(self) -> None:
        self._root = Path(tempfile.mkdtemp(prefix="grip-slurm-"))
        self.root.chmod(0o755)  # munged (user munge) must reach its folder inside
        socket = self._start_munge()
        for sub in ("ctld", "d"):
            (self.state / sub).mkdir(parents=True)
        self._write_conf(slurm_conf(self.state, socket, node_cpus(), node_memory_mb()))
        self._spawn("slurmctld", ["slurmctld", "-D", "-c"])
        self._spawn("slurmd", ["slurmd", "-D", "-N", NODE])
        self._wait_idle()

    def _start_munge(self) -> Path:
        """munged as user munge with a fresh 1024-byte key; returns its socket."""
        folder = self.root / "munge"
        folder.mkdir(mode=0o755)
        key = folder / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        for path in (folder, key):
            shutil.chown(path, "munge", "munge")
        socket = folder / "munge.socket.2"
        command = [
            "munged",
            "-F",
            f"--socket={socket}",
            f"--key-file={key}",
            f"--pid-file={folder / 'munged.pid'}",
            f"--log-file={folder / 'munged.log'}",
            f"--seed-file={folder / 'munged.seed'}",
        ]
        self._spawn("munged", command, user="munge")
        self._wait(lambda: socket.exists(), "munged's socket")
        return socket

    def _write_conf(self, text: str) -> None:
        """Back up an existing /etc/slurm/slurm.conf (unless a killed test left it), then write ours."""
        SLURM_CONF.parent.mkdir(parents=True, exist_ok=True)
        if SLURM_CONF.exists() and not SLURM_CONF.read_text(errors="replace").startswith(MARKER):
            self._backup = self.root / "slurm.conf.orig"
            shutil.copy2(SLURM_CONF, self._backup)
        self._wrote_conf = True
        SLURM_CONF.write_text(text)

    def _spawn(self, name: str, command: list[str], user: str | None = None) -> None:
        """Start one daemon in the foreground (its pid is ours to stop), output into its own log."""
        log = open(self.root / f"{name}.out", "wb")  # noqa: SIM115 (lives as long as the daemon)
        self._daemons[name] = subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, user=user, group=user
        )
        log.close()

    def _wait(self, ready, what: str) -> None:
        """Poll ``ready()`` until true; raise with the daemons' logs when a daemon died or time ran out."""
        deadline = time.monotonic() + self.start_timeout_s
        while not ready():
            dead = [name for name, proc in self._daemons.items() if proc.poll() is not None]
            if dead or time.monotonic() > deadline:
                why = f"{', '.join(dead)} exited" if dead else f"timed out after {self.start_timeout_s:.0f} s"
                raise RuntimeError(f"local SLURM did not start ({what}: {why})\n{self._outputs()}\n{self.logs()}")
            time.sleep(0.5)

    def _wait_idle(self) -> None:
        def idle() -> bool:
            out = subprocess.run(["sinfo", "-h", "-N", "-n", NODE, "-o", "%t"], capture_output=True, text=True)
            return out.returncode == 0 and out.stdout.strip() == "idle"

        self._wait(idle, "node idle in sinfo")

    def _outputs(self) -> str:
        return "\n".join(
            f"== {p.name}\n{p.read_text(errors='replace')[-2000:]}" for p in sorted(self.root.glob("*.out"))
        )

    def _stop(self) -> None:
        """Cancel jobs, stop the daemons (slurmd, slurmctld, munged) by their pids, restore /etc/slurm."""
        try:
            if "slurmctld" in self._daemons and self._daemons["slurmctld"].poll() is None:
                subprocess.run(["scancel", "--partition", PARTITION], capture_output=True, timeout=30)
            for name in ("slurmd", "slurmctld", "munged"):
                if name in self._daemons:
                    _terminate(self._daemons.pop(name))
        finally:
            self._restore_conf()
            if self._root is not None:
                shutil.rmtree(self._root, ignore_errors=True)
                self._root = None
            if self._lock is not None:
                os.close(self._lock)  # releases the flock
                self._lock = None

    def _restore_conf(self) -> None:
        if not self._wrote_conf:
            return
        if self._backup is not None:
            shutil.copy2(self._backup, SLURM_CONF)
        else:
            SLURM_CONF.unlink(missing_ok=True)
        self._wrote_conf = False
        self._backup = None


def _terminate(proc: subprocess.Popen, grace_s: float = 15.0) -> None:
    """SIGTERM one process we started, SIGKILL it if it outlives ``grace_s``."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=grace_s)
