# pyproject's addopts block the installed pytest11 entry point (`-p no:rig`) so that inside this
# repository the plugin is loaded from here, from the working tree, exactly once.
pytest_plugins = ["rig.pytest_plugin"]

# Property tests draw the same examples on every run: CI is deterministic like the emulator.
from hypothesis import settings  # noqa: E402

settings.register_profile("rig", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("rig")

# A suite started in the background by a non-interactive shell inherits SIGINT ignored, and so
# would every process it starts; the tests that stop a run as Ctrl-C does need it delivered.
import signal  # noqa: E402

signal.signal(signal.SIGINT, signal.default_int_handler)
