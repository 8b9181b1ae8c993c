"""A run's progress bar on stderr (:class:`_Progress`) and the running totals of its rows
(:class:`_Totals`), which the bar starts from and the run's summary is made of.
"""

from __future__ import annotations

import sys
import threading
from array import array
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

if TYPE_CHECKING:
    from esovg_drive.episode import EpisodeResult


def _flag(value: Any) -> bool:
    return value is True or value == "True"


class _Totals:
    """Running aggregates of a run's rows (written values or their CSV strings)."""

    def __init__(self) -> None:
        self.plan_ms = array("d")
        self.env_ms = array("d")
        self.speeds = array("d")
        self.lat_accel = array("d")  # |lateral acceleration| of every step, m/s^2
        self.times_to_goal = array("d")
        self.episodes = self.failed = self.crashed = self.offroad = self.no_path = 0
        self.succeeded = 0

    def add_steps(self, steps: list[dict[str, Any]]) -> None:
        self.plan_ms.extend(float(s["plan_ms"]) for s in steps)
        self.env_ms.extend(float(s["env_step_ms"]) for s in steps)
        self.lat_accel.extend(abs(float(s["lateral_accel_mps2"])) for s in steps)

    def add_row(self, row: dict[str, Any]) -> None:
        self.episodes += 1
        if _flag(row["failed"]):
            self.failed += 1
            return
        self.speeds.append(float(row["mean_speed_mps"]))
        self.crashed += int(_flag(row["crashed"]))
        self.offroad += int(_flag(row["offroad"]))
        self.no_path += int(row["n_no_path"] or 0)  # empty: an agent that does not plan
        if _flag(row["success"]):
            self.succeeded += 1
            self.times_to_goal.append(float(row["time_to_goal_s"]))


class _Progress:
    """The run's progress bar, on stderr: the steps played out of every episode's step
    limit, advanced per step where the backend reports steps (this process, local worker
    processes) and per episode on Ray, with the episodes done, failed and crashed in its
    postfix (without a known step limit it counts episodes). A failed episode gets one
    line on stderr, with or without the bar."""

    def __init__(
        self, enabled: bool, label: str, episodes: int, limit: int | None, totals: _Totals
    ) -> None:
        self.limit = limit
        self.episodes = episodes
        self.per_step = enabled and limit is not None
        """Whether steps are counted (else the bar moves as episodes end)."""
        self.n_done, self.failed, self.crashed = totals.episodes, totals.failed, totals.crashed
        per = limit or 1
        self.bar = tqdm(
            total=episodes * per,
            initial=self.n_done * per,
            desc=label,
            unit="step" if limit else "episode",
            disable=not enabled,
        )
        self._seen: dict[int, int] = {}
        self._ended: set[int] = set()
        self._lock = threading.Lock()

    def step(self, episode: int, step: int) -> None:
        """``episode`` has played ``step + 1`` steps."""
        if not self.per_step or episode in self._ended:
            return
        n = min(step + 1, self.limit or 0)
        with self._lock:
            seen = self._seen.get(episode, 0)
            if n > seen and episode not in self._ended:
                self._seen[episode] = n
                self.bar.update(n - seen)

    def end(self, result: EpisodeResult) -> None:
        """An episode ended: the rest of its step limit is counted, and a failure said."""
        row = result.row
        episode = int(row["episode"])
        failed = _flag(row["failed"])
        with self._lock:
            self._ended.add(episode)
            self.bar.update((self.limit or 1) - self._seen.pop(episode, 0))
            self.n_done += 1
            self.failed += int(failed)
            self.crashed += int(_flag(row["crashed"]))
            done = {"episodes": f"{self.n_done}/{self.episodes}", "failed": self.failed}
            self.bar.set_postfix({**done, "crashed": self.crashed})
            if failed:
                line = f"episode {episode} (seed {row['seed']}) failed: {row['error']}"
                tqdm.write(line, file=sys.stderr)

    def watch(self, counts: Any, episodes: Sequence[int], every_s: float = 0.25) -> Any:
        """Follow ``counts`` (steps played per episode, written by the worker processes)
        from a thread every ``every_s``; returns the function that stops it."""
        stop = threading.Event()

        def poll() -> None:
            while not stop.wait(every_s):
                for i in episodes:
                    if counts[i] and i not in self._ended:
                        self.step(i, counts[i] - 1)

        thread = threading.Thread(target=poll, name="esovg-progress", daemon=True)
        thread.start()

        def halt() -> None:
            stop.set()
            thread.join()

        return halt

    def close(self) -> None:
        self.bar.close()
