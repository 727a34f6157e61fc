"""The Uno's USB-serial bridge between the host and an emulated board's UART socket, for the
one thing of it that matters to the host: how late the board's bytes come up.

The 16U2's firmware (Arduino-usbserial) sends what the UART gave it to the host when 96 of its
128 bytes are waiting, or else at its flush timer, Timer0's overflow every 4.096 ms; a reply
may wait that long. The host's bytes go down at once. (The emulator has no USB: this models
the part a bench has and this machine has not.)"""

import select
import socket
import threading
import time
from contextlib import contextmanager

FLUSH_S = 0.004096  # 256 x 256 cycles of the 16U2's 16 MHz
NEARLY_FULL = 96


@contextmanager
def bridged(url: str):
    """A socket:// URL for the board at `url` (socket://127.0.0.1:PORT) behind the bridge;
    one host connection."""
    host_name, port = url[len("socket://"):].rsplit(":", 1)
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def carry():
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                host, _ = server.accept()
                break
            except TimeoutError:
                continue
        else:
            return
        board = socket.create_connection((host_name, int(port)))
        for s in (host, board):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        waiting, flush_at = b"", time.monotonic() + FLUSH_S
        try:
            while not stop.is_set():
                ready, _, _ = select.select([host, board], [], [],
                                            max(0.0, flush_at - time.monotonic()))
                if host in ready:
                    data = host.recv(4096)
                    if not data:
                        break
                    board.sendall(data)
                if board in ready:
                    data = board.recv(4096)
                    if not data:
                        break
                    waiting += data
                    if len(waiting) >= NEARLY_FULL:
                        host.sendall(waiting)
                        waiting = b""
                now = time.monotonic()
                if now >= flush_at:  # a free-running timer: the next overflow, not now + 4 ms
                    if waiting:
                        host.sendall(waiting)
                        waiting = b""
                    flush_at += FLUSH_S * (1 + int((now - flush_at) / FLUSH_S))
        except OSError:
            pass
        finally:
            host.close()
            board.close()

    thread = threading.Thread(target=carry, name="usb-bridge", daemon=True)
    thread.start()
    try:
        yield f"socket://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        server.close()
        thread.join(timeout=2)
