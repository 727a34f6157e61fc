# pyproject's addopts block the installed pytest11 entry point (`-p no:rig`) so that inside this
# repository the plugin is loaded from here, from the working tree, exactly once.
pytest_plugins = ["rig.pytest_plugin"]
