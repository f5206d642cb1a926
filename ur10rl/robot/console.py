"""The live console view of a running robot (the paper's visualization interface, in a terminal).

``LiveView`` redraws a small table (status, link, joints, TCP, distance to target, mu, kappa, sigma_min,
Algorithm 5's response and speed scale, the last action) from the safety monitor's events, with
``rich``'s ``Live`` at a few frames per second. It is optional: a monitor without a view prints
nothing; ``LiveView(console=rich.console.Console(file=...))`` renders to any stream (a non-terminal
stream gets the final frame only, which is what tests use).
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

__all__ = ["LiveView"]

_STYLE = {
    "NORMAL": "green",
    "WARNING": "yellow",
    "CRITICAL_WARNING": "red",
    "EMERGENCY_STOP": "bold red",
    "LINK_LOST": "bold red",
}


def _num(x: Any, fmt: str = ".4g") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


class LiveView:
    """A rich ``Live`` table fed by ``update(event)``.

    Args:
        title: the panel title (e.g. "ur10 @ 127.0.0.1").
        console: a ``rich.console.Console``; None makes one on stdout.
        refresh_hz: redraw rate.
    """

    def __init__(
        self, title: str = "ur10rl robot", console: Any | None = None, refresh_hz: float = 4.0
    ) -> None:
        self.title = title
        self._console = console
        self.refresh_hz = refresh_hz
        self._live = None
        self._lock = threading.Lock()
        self._event: dict[str, Any] = {}
        self._status = "starting"
        self._target: np.ndarray | None = None

    def start(self) -> None:
        from rich.console import Console
        from rich.live import Live

        if self._live is None:
            console = self._console if self._console is not None else Console()
            self._live = Live(
                self._render(),
                console=console,
                refresh_per_second=self.refresh_hz,
                get_renderable=self._render,
            )
            self._live.start()

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    def update(self, event: dict[str, Any], status: str | None = None, target: Any | None = None) -> None:
        with self._lock:
            self._event = dict(event)
            if status is not None:
                self._status = status
            if target is not None:
                self._target = np.asarray(target, dtype=np.float64)

    def _render(self):
        from rich.table import Table

        with self._lock:
            e, status, target = dict(self._event), self._status, self._target
        table = Table(title=self.title, show_header=False, expand=False)
        table.add_column("what", style="bold")
        table.add_column("value")
        response = e.get("response") or "-"
        table.add_row("status", status)
        table.add_row(
            "safety",
            f"[{_STYLE.get(response, 'white')}]{response}[/]  scale {_num(e.get('scale'), 'g')}"
            f"  monitor {_num(e.get('rate_hz'), 'g')} Hz",
        )
        table.add_row("action", str(e.get("action", "-")) + (f"  ({e['reason']})" if e.get("reason") else ""))
        q = e.get("q")
        table.add_row("q (deg)", "-" if q is None else " ".join(f"{math.degrees(v):7.1f}" for v in q))
        tcp = e.get("tcp")
        table.add_row("TCP (m)", "-" if tcp is None else " ".join(f"{v:7.3f}" for v in tcp[:3]))
        table.add_row("target (m)", "-" if target is None else " ".join(f"{v:7.3f}" for v in target))
        table.add_row("distance (m)", _num(e.get("distance"), ".3f"))
        table.add_row(
            "mu / kappa / sigma_min",
            f"{_num(e.get('mu'))} / {_num(e.get('kappa'))} / {_num(e.get('sigma_min'))}",
        )
        return table
