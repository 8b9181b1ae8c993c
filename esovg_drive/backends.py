"""Where a run's episodes are played: in this process, in local worker processes, or on Ray.

Every backend plays an episode the same way, with an :class:`EpisodeWorker` that builds the
env and the agent once and resets them per episode (the env is rebuilt after an episode that
raises), so the rows of an episode do not depend on where it ran, only on its seed.

* in this process (``local`` with one worker and no time limit): one episode after another,
  with no guard against hangs or crashes;
* ``local``: a pebble process pool; an episode past its time limit or whose worker dies is a
  failed row, and pebble starts a replacement worker;
* ``ray``: one Ray task per episode, scheduled by Ray on a local instance or a cluster.

Workers start with ``forkserver`` where the platform has it (else ``spawn``), never ``fork``:
the parent runs threads (the progress bar, the pool's manager) and may hold a pygame display,
neither of which survives a fork. The fork server imports highway-env once, so a replacement
worker starts in a fraction of a second.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from esovg_drive.presets import AgentPreset, EnvPreset

BACKENDS = ("local", "ray")
"""Values of ``run(backend=...)`` and ``esovg-drive run --backend``."""

#: Modules the fork server imports once, so that each worker is forked with them loaded.
_PRELOAD = ("esovg_drive.runner", "esovg_drive.agents", "highway_env")


class BackendError(ValueError):
    """A backend that cannot run: unknown, or its package is not installed."""


@dataclass(frozen=True)
class EpisodeJob:
    """Everything a worker process needs to play one episode (picklable)."""

    env_preset: EnvPreset
    agent_preset: AgentPreset
    episode: int
    seed: int
    max_steps: int | None
    out: Path
    observer: Any = None
    """An :class:`esovg_drive.runner.ObserverFactory`, called in the worker, or None."""
    timeout_s: float | None = field(default=None, compare=False)
    """Used by the Ray backend, whose tasks enforce their own time limit."""


class EpisodeTimeout(BaseException):
    """An episode that ran past its time limit (a ``BaseException``, so that a broad
    ``except Exception`` in env, agent or observer code cannot swallow the alarm)."""


def timeout_message(episode: int, timeout_s: float) -> str:
    """The ``error`` column of an episode that ran past ``timeout_s``."""
    return f"EpisodeTimeout: episode {episode} ran past the {timeout_s:g} s limit"


def exception_message(exc: BaseException) -> str:
    """The ``error`` column of an episode that raised ``exc``: one line, at most 500 chars."""
    return f"{type(exc).__name__}: {exc}".replace("\n", " ").replace("\r", " ")[:500]


def failed_result(episode: int, seed: int, error: str, trace: str = "") -> Any:
    """The :class:`esovg_drive.runner.EpisodeResult` of a failed episode: no step rows."""
    from esovg_drive.episode import EPISODE_FIELDS, EpisodeResult

    row: dict[str, Any] = {key: "" for key in EPISODE_FIELDS}
    row.update(episode=episode, seed=seed, failed=True, error=error)
    return EpisodeResult(row, [], trace)


class EpisodeWorker:
    """Plays episodes of one env preset and one agent preset, building each once."""

    def __init__(
        self, env_preset: EnvPreset, agent_preset: AgentPreset, observer: Any = None
    ) -> None:
        self.env_preset = env_preset
        self.agent_preset = agent_preset
        self.observer = observer
        self.render_mode = observer.render_mode if observer is not None else None
        self.on_step: Callable[[int, int], None] | None = None
        """Called with ``(episode, step)`` after each step (the progress bar), or None."""
        self._env: Any = None
        self._agent: Any = None

    def matches(self, job: EpisodeJob) -> bool:
        """Whether this worker's env and agent serve ``job`` (its observer is taken as is)."""
        render_mode = job.observer.render_mode if job.observer is not None else None
        return (job.env_preset, job.agent_preset, render_mode) == (
            self.env_preset,
            self.agent_preset,
            self.render_mode,
        )

    def prepare(self) -> None:
        """Build the env and the agent now; a failure is left for :meth:`play` to record."""
        from esovg_drive.agents import make_agent
        from esovg_drive.runner import make_env

        with contextlib.suppress(Exception):
            if self._env is None:
                self._env = make_env(self.env_preset, self.render_mode)
            if self._agent is None:
                self._agent = make_agent(self.agent_preset)

    def play(self, episode: int, seed: int, max_steps: int | None, out: Path) -> Any:
        """One episode's :class:`~esovg_drive.runner.EpisodeResult`; an exception that the
        episode raises becomes a failed result (KeyboardInterrupt and the like propagate)."""
        from esovg_drive.agents import make_agent
        from esovg_drive.runner import make_env, run_episode

        try:
            if self._env is None:
                self._env = make_env(self.env_preset, self.render_mode)
            if self._agent is None:
                self._agent = make_agent(self.agent_preset)
            watcher = self.observer(out, episode) if self.observer is not None else None
            return run_episode(
                self._env, self._agent, episode, seed, max_steps, watcher, on_step=self.on_step
            )
        except EpisodeTimeout:
            raise
        except Exception as exc:  # an episode that raises is recorded; the run goes on
            trace = traceback.format_exc(limit=3)
            env, self._env = self._env, None  # rebuilt for the next episode
            if env is not None:
                with contextlib.suppress(Exception):  # a broken env may not close: drop it
                    env.close()
            return failed_result(episode, seed, exception_message(exc), trace)

    def close(self) -> None:
        """Close the worker's env (the agent holds nothing to release)."""
        if self._env is not None:
            self._env.close()
            self._env = None


# ---------------------------------------------------------------------------------------------
# Worker-process side: one EpisodeWorker per process, kept between tasks.

_worker: EpisodeWorker | None = None
_step_counts: Any = None
"""The parent's shared array of steps played per episode (its progress bar), or None."""


def _count_step(episode: int, step: int) -> None:
    """Note in :data:`_step_counts` that ``episode`` has played ``step + 1`` steps."""
    if _step_counts is not None and 0 <= episode < len(_step_counts):
        _step_counts[episode] = step + 1


def prepare_worker(
    env_preset: EnvPreset, agent_preset: AgentPreset, observer: Any, step_counts: Any = None
) -> None:
    """Pool initializer: build this process's env and agent before its first episode, so
    that the episode time limit does not count them. Never raises (pebble would restart
    the worker forever): a failure is recorded by the first episode. ``step_counts``: a
    shared array (``multiprocessing.RawArray``) the worker writes each episode's steps
    played into, for the parent's progress bar, or None."""
    global _worker, _step_counts
    _step_counts = step_counts
    with contextlib.suppress(Exception):
        _worker = EpisodeWorker(env_preset, agent_preset, observer)
        _worker.on_step = _count_step if step_counts is not None else None
        _worker.prepare()


def _worker_for(job: EpisodeJob) -> EpisodeWorker:
    global _worker
    if _worker is None or not _worker.matches(job):
        if _worker is not None:
            _worker.close()
        _worker = EpisodeWorker(job.env_preset, job.agent_preset, job.observer)
        _worker.on_step = _count_step if _step_counts is not None else None
    _worker.observer = job.observer
    return _worker


def play_job(job: EpisodeJob) -> Any:
    """Play ``job`` in this (worker) process, reusing its env and agent between episodes."""
    return _worker_for(job).play(job.episode, job.seed, job.max_steps, job.out)


def play_job_with_alarm(job: EpisodeJob) -> Any:
    """:func:`play_job` under a SIGALRM time limit (Ray tasks: Ray has no task timeout).

    The env and the agent are built before the alarm is set (an alarm in the middle of an
    import would leave the module half made). The alarm interrupts Python code only: an
    episode stuck inside a C call is not stopped.
    """
    limit = job.timeout_s
    if not limit or threading.current_thread() is not threading.main_thread():
        return play_job(job)
    _worker_for(job).prepare()

    def expire(signum: int, frame: Any) -> None:
        raise EpisodeTimeout(timeout_message(job.episode, limit))

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        return play_job(job)
    except EpisodeTimeout as exc:
        global _worker
        if _worker is not None:  # the env was left mid-step: build a new one
            _worker._env = None
        return failed_result(job.episode, job.seed, str(exc))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


# ---------------------------------------------------------------------------------------------
# Parent side: each backend yields results in the order the episodes finish.


def start_context() -> multiprocessing.context.BaseContext:
    """``forkserver`` (with highway-env preloaded) where available, else ``spawn``."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(_PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")


def _exit_reason(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def play_local(
    jobs: Sequence[EpisodeJob], workers: int, timeout_s: float | None, step_counts: Any = None
) -> Iterator[Any]:
    """Play ``jobs`` on a pebble pool of ``workers`` processes, yielding results as they end;
    the workers write the steps each episode has played into ``step_counts`` (a shared
    array indexed by episode, see :func:`prepare_worker`) when it is given."""
    from concurrent.futures import as_completed

    from pebble import ProcessExpired, ProcessPool

    first = jobs[0]
    pool = ProcessPool(
        max_workers=workers,
        context=start_context(),
        initializer=prepare_worker,
        initargs=(first.env_preset, first.agent_preset, first.observer, step_counts),
    )
    try:
        futures = {pool.schedule(play_job, args=(job,), timeout=timeout_s): job for job in jobs}
        for future in as_completed(futures):
            job = futures.pop(future)  # type: ignore[call-overload]  # let both go
            try:
                yield future.result()
            except TimeoutError:
                assert timeout_s is not None
                yield failed_result(job.episode, job.seed, timeout_message(job.episode, timeout_s))
            except ProcessExpired as exc:
                reason = f"WorkerDied: the worker process died ({_exit_reason(exc.exitcode)})"
                yield failed_result(job.episode, job.seed, reason)
            except Exception as exc:  # e.g. a result that cannot be pickled
                yield failed_result(job.episode, job.seed, exception_message(exc))
    except BaseException:
        pool.stop()
        pool.join()
        raise
    pool.close()
    pool.join()


def require_ray() -> Any:
    """Import ray, or raise :class:`BackendError` naming ``--backend`` and the extra."""
    try:
        import ray
    except ImportError as exc:
        raise BackendError(
            '--backend ray: ray is not installed; install it with `pip install "esovg-drive[ray]"`'
        ) from exc
    return ray


def play_ray(
    jobs: Sequence[EpisodeJob], workers: int, address: str | None, info: dict[str, Any]
) -> Iterator[Any]:
    """Play ``jobs`` as Ray tasks (one CPU each), yielding results as they end.

    Without ``address``, a local Ray instance of ``workers`` CPUs is started and shut down at
    the end; with one, the run joins that cluster (``"auto"`` finds a local one) and leaves
    it running. ``info`` receives the number of CPUs Ray offers (``"workers"``).
    """
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
    try:
        info["workers"] = int(ray.cluster_resources().get("CPU", workers))
        task = ray.remote(num_cpus=1, max_retries=0)(play_job_with_alarm)
        refs = {task.remote(job): job for job in jobs}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                job = refs.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.WorkerCrashedError:
                    yield failed_result(
                        job.episode, job.seed, "WorkerDied: the Ray worker process died"
                    )
                except ray.exceptions.RayError as exc:
                    yield failed_result(job.episode, job.seed, exception_message(exc))
    except BaseException:
        for ref in list(refs):
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
