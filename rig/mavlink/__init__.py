"""MAVLink v2 on the wire: the generated dialect, the link that frames it, and .tlog files."""
