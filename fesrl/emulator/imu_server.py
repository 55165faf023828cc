"""Emulated BNO055 sensors on a byte stream: one ``Bno055Emulator`` served on a pseudo-terminal or a TCP port.

``PtyBno055Server(Bno055Emulator(fn))`` serves one sensor on ``.device_path``, which ``Bno055`` opens like a
USB-serial adapter; ``TcpBno055Server`` on ``.url`` (``socket://host:port``). Each serves from its own thread.
"""

from __future__ import annotations

import os
import select
import socket
import threading
import tty

from fesrl.emulator.imu import Bno055Emulator


class _Server:
    """Serve one emulator over a byte stream from a thread; subclasses provide the file descriptors."""

    _POLL_S = 0.01

    def __init__(self, emulator: Bno055Emulator, name: str) -> None:
        self.emulator = emulator
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)

    def _stream_fd(self) -> int | None:
        raise NotImplementedError

    def _serve(self) -> None:
        while not self._stop.is_set():
            fd = self._stream_fd()
            if fd is None:
                continue
            try:
                ready, _, _ = select.select([fd], [], [], self._POLL_S)
                data = os.read(fd, 4096) if ready else b""
                if ready and not data:
                    self._on_eof()
                    continue
                out = self.emulator.receive(data) if data else self.emulator.poll()
                while out:
                    out = out[os.write(fd, out) :]
            except OSError:
                self._on_eof()

    def _on_eof(self) -> None:
        self._stop.wait(self._POLL_S)

    def __enter__(self) -> _Server:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        raise NotImplementedError


class PtyBno055Server(_Server):
    """One emulated BNO055 on a pseudo-terminal: open ``device_path`` as the serial port.

    ``close()`` closes the master end: the client's reads then fail (pyserial ``SerialException``), as when a
    USB-serial adapter is unplugged.
    """

    def __init__(self, emulator: Bno055Emulator) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.device_path = os.ttyname(self._slave)
        super().__init__(emulator, f"bno055-pty {self.device_path}")
        self._closed = False
        self._thread.start()

    def _stream_fd(self) -> int | None:
        return self._master

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(timeout=1.0)
        os.close(self._master)
        os.close(self._slave)


class TcpBno055Server(_Server):
    """One emulated BNO055 on a TCP port of localhost, one client at a time: open ``url`` (``socket://...``)."""

    def __init__(self, emulator: Bno055Emulator, host: str = "127.0.0.1", port: int = 0) -> None:
        self._listener = socket.create_server((host, port))
        self._listener.settimeout(self._POLL_S)
        self.url = "socket://{}:{}".format(*self._listener.getsockname()[:2])
        self._client: socket.socket | None = None
        super().__init__(emulator, f"bno055-tcp {self.url}")
        self._thread.start()

    def _stream_fd(self) -> int | None:
        if self._client is None:
            try:
                self._client, _ = self._listener.accept()
            except (TimeoutError, OSError):
                return None
        return self._client.fileno()

    def _on_eof(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._on_eof()
        self._listener.close()
