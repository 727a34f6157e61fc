"""An RFC2217 port (a serial port over telnet, as ser2net serves a labgrid place's) that keeps
up with the firmware at 1 Mbaud.

pyserial's rfc2217.Serial decodes the telnet stream a byte at a time in Python and queues
each byte on its own: about 100 kB/s of MAVLink records then take a core, and on a loaded
host the replies the bench waits for come seconds late. This port is that class with the
stream decoded a run of data at a time (TelnetDecoder: same telnet rules, same option
handling by pyserial) and what arrived kept in one buffer."""

import threading

from serial import SerialException, rfc2217
from serial.serialutil import PortNotOpenError, Timeout

IAC, SB, SE = rfc2217.IAC, rfc2217.SB, rfc2217.SE
NEGOTIATIONS = (rfc2217.DO, rfc2217.DONT, rfc2217.WILL, rfc2217.WONT)


class TelnetDecoder:
    """A telnet byte stream split into data and commands, fed in chunks as they arrive.

    feed(chunk) returns events in stream order: ("data", bytes) for serial data (IAC IAC is
    one 0xFF), ("command", byte) for another telnet command, ("negotiate", command, option)
    for DO/DONT/WILL/WONT, ("subnegotiation", bytes) for what stood between IAC SB and IAC SE
    (IAC IAC within it one 0xFF too)."""

    NORMAL, IAC_SEEN, NEGOTIATE = range(3)

    def __init__(self):
        self.mode = self.NORMAL
        self.sub = None  # bytearray while inside a subnegotiation
        self.command = None

    def feed(self, chunk: bytes) -> list:
        out = []
        i, n = 0, len(chunk)
        while i < n:
            if self.mode == self.NORMAL:
                j = chunk.find(IAC, i)
                end = n if j < 0 else j
                if end > i:
                    self._data(chunk[i:end], out)
                if j < 0:
                    break
                self.mode, i = self.IAC_SEEN, j + 1
                continue
            byte = chunk[i:i + 1]
            i += 1
            if self.mode == self.NEGOTIATE:
                out.append(("negotiate", self.command, byte))
                self.mode = self.NORMAL
            elif byte == IAC:
                self._data(IAC, out)
                self.mode = self.NORMAL
            elif byte == SB:
                self.sub, self.mode = bytearray(), self.NORMAL
            elif byte == SE:
                out.append(("subnegotiation", bytes(self.sub or b"")))
                self.sub, self.mode = None, self.NORMAL
            elif byte in NEGOTIATIONS:
                self.command, self.mode = byte, self.NEGOTIATE
            else:
                out.append(("command", byte))
                self.mode = self.NORMAL
        return out

    def _data(self, data: bytes, out: list) -> None:
        if self.sub is not None:
            self.sub += data
        elif out and out[-1][0] == "data":
            out[-1] = ("data", out[-1][1] + data)
        else:
            out.append(("data", data))


class Serial(rfc2217.Serial):
    """pyserial's RFC2217 port, its received data decoded in runs and buffered as one."""

    def open(self):
        self._rx = bytearray()
        self._rx_lock = threading.Lock()
        self._arrived = threading.Event()
        self._eof = False
        super().open()

    def _telnet_read_loop(self):
        decoder = TelnetDecoder()
        try:
            while self.is_open:
                try:
                    data = self._socket.recv(65536)
                except TimeoutError:
                    continue  # out of recv from time to time to see whether still open
                except OSError:
                    data = b""
                if not data:
                    self._eof = True
                    self._arrived.set()
                    break
                for event in decoder.feed(data):
                    kind = event[0]
                    if kind == "data":
                        with self._rx_lock:
                            self._rx += event[1]
                        self._arrived.set()
                    elif kind == "negotiate":
                        self._telnet_negotiate_option(event[1], event[2])
                    elif kind == "subnegotiation":
                        self._telnet_process_subnegotiation(event[1])
                    else:
                        self._telnet_process_command(event[1])
        finally:
            if self.logger:
                self.logger.debug("read thread terminated")

    @property
    def in_waiting(self):
        if not self.is_open:
            raise PortNotOpenError()
        return len(self._rx)

    def read(self, size=1):
        if not self.is_open:
            raise PortNotOpenError()
        timeout = Timeout(self._timeout)
        while len(self._rx) < size and not self._eof:
            if self._thread is None or not self._thread.is_alive():
                raise SerialException("connection failed (reader thread died)")
            self._arrived.clear()
            if len(self._rx) >= size or self._eof:
                break
            if not self._arrived.wait(timeout.time_left()) or timeout.expired():
                break
        with self._rx_lock:
            data = bytes(self._rx[:size])
            del self._rx[:size]
        return data

    def reset_input_buffer(self):
        if not self.is_open:
            raise PortNotOpenError()
        self.rfc2217_send_purge(rfc2217.PURGE_RECEIVE_BUFFER)
        with self._rx_lock:
            self._rx.clear()
