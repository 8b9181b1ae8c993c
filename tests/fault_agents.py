"""Test helpers imported by worker processes (``tests/`` is on their path, see conftest).

:class:`FaultyAgent` is the planning agent, except in the episodes whose seeds
:data:`FAULTS` names: there, at its third step, it raises, exits its process, kills it
with SIGKILL or hangs. Agent presets name it as ``"fault_agents:FaultyAgent"``.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from esovg_drive.agents import PlanningAgent

#: What goes wrong in the episode of each seed.
FAULTS = {11: "raise", 12: "exit", 13: "sigkill", 21: "hang"}


class FaultyAgent(PlanningAgent):
    """A planning agent that fails as :data:`FAULTS` says at the third step of an episode."""

    def reset(self, env: Any) -> None:
        super().reset(env)
        self._fault = FAULTS.get(env.unwrapped.np_random_seed)
        self._steps = 0

    def act(self, env: Any) -> Any:
        self._steps += 1
        if self._steps == 3 and self._fault is not None:
            if self._fault == "raise":
                raise RuntimeError("planner exploded")
            if self._fault == "exit":
                os._exit(3)
            if self._fault == "sigkill":
                os.kill(os.getpid(), signal.SIGKILL)
            if self._fault == "hang":
                time.sleep(600)
        return super().act(env)


def faulty_agent_preset(tmp_path: Path) -> Path:
    """An agent preset file: the esovg preset with :class:`FaultyAgent`."""
    path = tmp_path / "faulty.toml"
    path.write_text('inherits = "esovg"\nclass = "fault_agents:FaultyAgent"\n')
    return path


@dataclass(frozen=True)
class PidObserverFactory:
    """An observer factory whose observers note the process that played each episode."""

    render_mode: str | None = None

    def __call__(self, out: Path, episode: int) -> PidObserver:
        return PidObserver(out / f"observer-{episode}.txt")


@dataclass
class PidObserver:
    path: Path
    steps: int = 0

    def on_reset(self, env: Any, agent: Any, episode: int) -> None:
        self.steps = 0

    def on_step(self, env: Any, agent: Any, episode: int, step: int) -> None:
        self.steps += 1

    def on_end(self, env: Any, agent: Any, episode: int) -> None:
        self.path.write_text(f"{os.getpid()} {self.steps}\n")
