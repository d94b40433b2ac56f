"""A real Dask cluster of separate processes for the tests: ``dask-scheduler`` and ``dask-worker``
started as a user starts them (with this interpreter), in a folder of their own and without the
plugin on their ``sys.path`` (no PYTHONPATH), so that a worker imports ``perspective_relief`` only
from the folder render_many gives it."""
import contextlib
import json
import os
import signal
import subprocess
import sys
import time

# Seconds the processes have to start (the interpreter imports distributed, numpy, tornado...).
START = 60.0


class Cluster:
    """The address of a running scheduler, and how to start and stop processes of it."""

    def __init__(self, folder, settings=None):
        self.folder = folder
        self.scheduler_file = str(folder / "scheduler.json")
        self.environment = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
        self.environment.update(settings or {})
        self.processes, self.logs = [], []
        self.scheduler = self._start("scheduler", [sys.executable, "-m", "distributed.cli.dask_scheduler",
                                                   "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                                   "--scheduler-file", self.scheduler_file])
        deadline = time.monotonic() + START
        while not os.path.exists(self.scheduler_file):
            if time.monotonic() > deadline or self.scheduler.poll() is not None:
                raise RuntimeError(f"dask-scheduler did not start: {self.log('scheduler')}")
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written as the scheduler starts listening
        with open(self.scheduler_file, encoding="utf-8") as stream:
            self.address = json.load(stream)["address"]

    def _start(self, name, command):
        log = open(self.folder / f"{name}.log", "wb")  # noqa: SIM115 - closed with the cluster
        self.logs.append(log)
        process = subprocess.Popen(command, cwd=self.folder, env=self.environment, stdout=log,
                                   stderr=subprocess.STDOUT, start_new_session=True)
        self.processes.append(process)
        return process

    def log(self, name) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")[-3000:]

    def worker(self, name, nanny=True):
        """Start one worker of one thread (with its nanny unless `nanny` is False); returns its process
        (the nanny's, or the worker's)."""
        return self._start(name, [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                  self.scheduler_file, "--nthreads", "1", "--no-dashboard", "--name", name,
                                  "--local-directory", str(self.folder / name)]
                           + ([] if nanny else ["--no-nanny"]))

    def stop_scheduler(self):
        """Stop the scheduler as its user would (SIGTERM), and wait for it to end."""
        self.scheduler.send_signal(signal.SIGTERM)
        self.scheduler.wait(30)

    def close(self):
        for process in reversed(self.processes):  # each process group started here, by its id
            if process.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait(15)
        for log in self.logs:
            log.close()


@contextlib.contextmanager
def dask_cluster(folder, settings=None):
    """A scheduler running in `folder` (a Cluster); every process started of it is stopped at the end.
    `settings` are environment variables of its processes (Dask's configuration: DASK_...)."""
    folder.mkdir(parents=True, exist_ok=True)
    cluster = Cluster(folder, settings)
    try:
        yield cluster
    finally:
        cluster.close()


def wait_for_workers(client, count, timeout=START):
    """Wait until the scheduler of `client` has `count` workers; returns their addresses."""
    deadline = time.monotonic() + timeout
    while len(client.nthreads()) != count:
        if time.monotonic() > deadline:
            raise RuntimeError(f"the scheduler has {len(client.nthreads())} workers, not {count}")
        time.sleep(0.1)
    return sorted(client.nthreads())
