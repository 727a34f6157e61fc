"""Finding a Uno: the serial ports this host has, and which look like a Uno's USB bridge."""


from serial.tools import list_ports

# USB bridges found on Unos and their clones: (VID, PID or None for any) -> description.
UNO_BRIDGES = {
    (0x2341, 0x0043): "Arduino Uno (ATmega16U2)",
    (0x2341, 0x0001): "Arduino Uno (ATmega8U2)",
    (0x2341, 0x0243): "Arduino Uno R3 (ATmega16U2)",
    (0x2A03, 0x0043): "Arduino Uno (arduino.org)",
    (0x1A86, 0x7523): "Uno clone (CH340)",
    (0x0403, 0x6001): "Uno clone or FTDI adapter (FT232R)",
}


def guess_uno(vid: int | None, pid: int | None) -> str | None:
    """What a USB VID/PID says about a board, or None if it is not a known Uno bridge."""
    if vid is None:
        return None
    return UNO_BRIDGES.get((vid, pid))


def describe_ports() -> list[str]:
    """One line per serial port: device, VID:PID, description, and whether it looks like a Uno."""
    lines = []
    for port in sorted(list_ports.comports(), key=lambda p: p.device):
        ids = f"{port.vid:04x}:{port.pid:04x}" if port.vid is not None else "-"
        guess = guess_uno(port.vid, port.pid)
        lines.append(f"{port.device}\t{ids}\t{port.description}"
                     + (f"\t<- {guess}" if guess else ""))
    return lines or ["no serial ports found (is the Uno plugged in? `dmesg | tail` tells)"]
