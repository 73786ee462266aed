"""
Where the runs of a benchmark execute: threads of this process (``local``) or Ray tasks (``ray``).

Both backends run the same :func:`run_job` (``python -m sb3_rlad.train`` in a subprocess, retried once
when it crashes) and feed its events to the same :class:`Display`: a live line per run and an overall bar.
"""

import os
import re
import subprocess
import sys
import threading
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

EVAL_LINE = re.compile(r"Eval num_timesteps=(\d+), .*normalized score (\S+)")
SAVED_LINE = re.compile(r"Saved to (.+)")
ATTEMPTS = 2  # a crashed run is retried once (it resumes from its last checkpoint)


@dataclass(frozen=True)
class Job:
    """
    One run of the grid.

    :param algo: Algorithm name
    :param dataset: Dataset id (``--env``)
    :param seed: Seed
    :param n_timesteps: Its gradient steps, for the progress line
    :param argv: Arguments of ``python -m sb3_rlad.train``
    """

    algo: str
    dataset: str
    seed: int
    n_timesteps: int
    argv: tuple[str, ...]

    @property
    def name(self) -> str:
        """:return: ``algo dataset seed N``"""
        return f"{self.algo} {self.dataset} seed {self.seed}"

    @property
    def log_name(self) -> str:
        """:return: File name of the run's output log"""
        return f"{self.algo}_{self.dataset.replace('/', '-')}_seed{self.seed}.log"


@dataclass
class Outcome:
    """
    :param job: The run
    :param folder: Its finished run folder (None if it failed twice)
    :param attempts: Attempts made
    :param error: The end of its output when it failed
    """

    job: Job
    folder: Path | None
    attempts: int
    error: str | None = None


@dataclass(frozen=True)
class Started:
    """
    An attempt of a run started.

    :param job: The run
    :param attempt: The attempt's number (2: the retry)
    """

    job: Job
    attempt: int


@dataclass(frozen=True)
class Evaluated:
    """
    A run evaluated its policy.

    :param job: The run
    :param step: Gradient steps done
    :param score: The normalized score, as the run printed it
    """

    job: Job
    step: int
    score: str


Event = Started | Evaluated | Outcome
FinishedRun = Callable[[Job], Path | None]


def silence_stdout() -> None:
    """Send whatever is printed to standard output from now on to ``os.devnull`` (its reader has gone: ``| head``)."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


class _PipeSafeConsole(Console):
    """A rich console that goes quiet when its reader has gone, where rich's own exits the process."""

    def on_broken_pipe(self) -> None:
        self.quiet = True
        silence_stdout()


class Display:
    """
    Rich progress: an overall bar over the runs, and a live line per running run (step and last score).

    :param n_jobs: Runs to do
    :param n_skipped: Runs already finished
    """

    def __init__(self, n_jobs: int, n_skipped: int):
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=_PipeSafeConsole(),
            transient=False,
        )
        self.overall = self.progress.add_task(f"runs ({n_skipped} already finished)", total=n_jobs)
        self.outcomes: dict[Job, Outcome] = {}
        self._tasks: dict[Job, TaskID] = {}
        self._lock = threading.Lock()

    def __enter__(self) -> "Display":
        self.progress.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.progress.stop()

    def show(self, event: Event) -> None:
        """
        :param event: An event of a run; its :class:`Outcome` is kept in :attr:`outcomes`
        """
        with self._lock:
            job = event.job
            if isinstance(event, Started):
                retry = f" (retry {event.attempt - 1})" if event.attempt > 1 else ""
                if job in self._tasks:
                    self.progress.update(self._tasks[job], description=f"{job.name}{retry}", completed=0)
                else:
                    self._tasks[job] = self.progress.add_task(f"{job.name}{retry}", total=job.n_timesteps)
            elif isinstance(event, Evaluated):
                self.progress.update(self._tasks[job], completed=event.step, description=f"{job.name}: score {event.score}")
            else:
                self.outcomes[job] = event
                if event.folder is None:
                    status = f"FAILED after {event.attempts} attempts"
                else:
                    status = f"{'done' if event.attempts else 'already finished'} in {event.folder}"
                self.progress.console.print(f"{job.name}: {status}", soft_wrap=True)
                task = self._tasks.pop(job, None)
                if task is not None:
                    self.progress.remove_task(task)
                self.progress.advance(self.overall)


def _attempt(job: Job, log_file: Path) -> Generator[Evaluated, None, tuple[Path | None, str]]:
    """
    Run ``python -m sb3_rlad.train`` once, teeing its output to ``log_file``.

    :param job: The run
    :param log_file: Its output log (appended to)
    :return: Its evaluations; then the finished run folder (None if the run failed) and the end of its output
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "sb3_rlad.train", *job.argv]
    folder, tail = None, list[str]()
    pipe = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True, "env": env}
    with open(log_file, "a") as log, subprocess.Popen(command, **pipe) as process:  # type: ignore[call-overload]
        assert process.stdout is not None
        for line in process.stdout:
            log.write(line)
            tail = [*tail[-19:], line]
            if (evaluation := EVAL_LINE.search(line)) is not None:
                yield Evaluated(job, int(evaluation.group(1)), evaluation.group(2))
            if (saved := SAVED_LINE.match(line)) is not None:
                folder = Path(saved.group(1).strip())
    return (folder if process.returncode == 0 else None), "".join(tail)


def run_job(job: Job, log_dir: Path, finished_run: FinishedRun) -> Iterator[Event]:
    """
    Run one job, retrying it once when it crashes (the retry resumes from its last checkpoint), unless it was
    finished meanwhile (by another invocation over the same runs). It runs where the backend puts it (a thread, a
    Ray task); its events go to the :class:`Display`.

    :param job: The run
    :param log_dir: Folder of the runs' output logs
    :param finished_run: The folder of the job's finished run, or None
    :return: Its events, the last one its :class:`Outcome` (``attempts=0`` when it was already finished)
    """
    if (done := finished_run(job)) is not None:
        yield Outcome(job, done, attempts=0)
        return
    error = ""
    for attempt in range(1, ATTEMPTS + 1):
        yield Started(job, attempt)
        folder, error = yield from _attempt(job, log_dir / job.log_name)
        if folder is not None:
            yield Outcome(job, folder, attempt)
            return
    yield Outcome(job, None, ATTEMPTS, error)


def _run_local_job(job: Job, log_dir: Path, display: Display, finished_run: FinishedRun) -> None:
    for event in run_job(job, log_dir, finished_run):
        display.show(event)


def run_local(
    jobs: Sequence[Job], max_workers: int, log_dir: Path, display: Display, finished_run: FinishedRun
) -> list[Outcome]:
    """
    Run the jobs as ``python -m sb3_rlad.train`` subprocesses, ``max_workers`` at a time (one torch thread each).

    :param jobs: The runs
    :param max_workers: Runs at a time
    :param log_dir: Folder of the runs' output logs
    :param display: Progress display
    :param finished_run: The folder of a job's finished run, or None; asked when the job's turn comes
    :return: The outcomes, in the order of ``jobs``
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=max_workers) as executor:
        list(executor.map(lambda job: _run_local_job(job, log_dir, display, finished_run), jobs))  # re-raises a thread's error
    return [display.outcomes[job] for job in jobs]


def run_ray(
    jobs: Sequence[Job],
    max_workers: int,
    log_dir: Path,
    display: Display,
    finished_run: FinishedRun,
    address: str | None = None,
    gpu: bool = True,
) -> list[Outcome]:
    """
    Run the jobs as Ray tasks of :func:`run_job`, each asking for one CPU and, when the cluster has GPUs and
    ``gpu`` is set, ``1 / max_workers`` of a GPU (``max_workers`` runs share a GPU, as on the local backend).
    Their events stream back to ``display`` as they happen. Ray is shut down at the end (a local Ray stops).

    :param jobs: The runs
    :param max_workers: CPUs of the local Ray started when ``address`` is None
    :param log_dir: Folder of the runs' output logs (on a cluster: a path every node sees, as the log folder)
    :param display: Progress display
    :param finished_run: The folder of a job's finished run, or None; asked when the job's turn comes (a module-level
        function, which Ray sends to its workers by reference)
    :param address: Address of an existing Ray cluster (None: start a local Ray, without dashboard)
    :param gpu: Whether a run may use a GPU (``--device`` is not ``cpu``)
    :return: The outcomes, in the order of ``jobs``
    """
    import ray  # optional: pip install "sb3-rlad[ray]"

    log_dir.mkdir(parents=True, exist_ok=True)
    # address "local": a new local Ray even when one is already running on this machine
    ray.init(address=address or "local", num_cpus=None if address else max_workers, include_dashboard=False)
    try:
        num_gpus = 1 / max_workers if gpu and ray.cluster_resources().get("GPU", 0) > 0 else 0
        task = ray.remote(num_cpus=1, num_gpus=num_gpus)(run_job)
        running = [task.remote(job, log_dir, finished_run) for job in jobs]
        while running:
            ready, running = ray.wait(running)
            events = cast(Iterator["ray.ObjectRef[Event]"], ready[0])  # the ObjectRefGenerator of a job's events
            try:
                event = ray.get(next(events))
            except StopIteration:
                continue
            display.show(event)
            running += ready
    finally:
        ray.shutdown()
    return [display.outcomes[job] for job in jobs]
