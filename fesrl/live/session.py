"""The live view's life around one command: started from the config's ``live`` keys, the address printed first,
stopped at the end whatever happens."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

from omegaconf import DictConfig

from fesrl import live
from fesrl.config import drives_device
from fesrl.live.server import LOOPBACK_HOSTS, LiveView

LAYOUT = "docs/foxglove/fesrl_layout.json"


def live_enabled(cfg: DictConfig) -> bool:
    """``live.enabled``, or when it is null: on for ``scenario=real`` (devices, emulator, simulated person)."""
    enabled = cfg.live.enabled
    return cfg.scenario.name == "real" if enabled is None else bool(enabled)


def status_line_enabled(cfg: DictConfig) -> bool:
    """``live.status_line``, or when it is null: on for ``scenario=real`` on devices (a stimulator, emulated or not)
    when stdout is a terminal."""
    wanted = cfg.live.status_line
    if wanted is not None:
        return bool(wanted)
    return cfg.scenario.name == "real" and drives_device(cfg) and sys.stdout.isatty()


@contextlib.contextmanager
def serving(cfg: DictConfig) -> Iterator[LiveView | None]:
    """Run the body with the live view installed (``fesrl.live.current()``) when the config enables it.

    A server that cannot start (e.g. the host is not this machine's) is one line on stderr; the run goes on. The
    terminal status line is set up here too (``status_line_enabled``).
    """
    live.show_status_line(status_line_enabled(cfg))
    try:
        with _view(cfg) as view:
            yield view
    finally:
        live.show_status_line(False)


@contextlib.contextmanager
def _view(cfg: DictConfig) -> Iterator[LiveView | None]:
    if not live_enabled(cfg):
        yield None
        return
    host, port = str(cfg.live.host), int(cfg.live.port)
    if host not in LOOPBACK_HOSTS:
        print(f"live view: WARNING: listening on {host}, not only this machine: anyone who can reach it can watch "
              "the session (view only)", file=sys.stderr)  # fmt: skip
    try:
        view = LiveView.start(host, port, int(cfg.live.queue_size))
    except (RuntimeError, OSError) as error:
        print(f"live view: not started ({str(error).splitlines()[0]}); the run goes on without it", file=sys.stderr)
        yield None
        return
    print(f"live view: {view.url} (Foxglove: Open connection > Foxglove WebSocket; layout {LAYOUT})", flush=True)
    live.install(view)
    try:
        yield view
    finally:
        live.install(None)
        view.close()
