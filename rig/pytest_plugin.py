"""rig's pytest plugin: options, markers and fixtures for the HIL suite."""


def pytest_configure(config):
    config.addinivalue_line("markers", "hil: runs against the selected rig (emulator by default)")
