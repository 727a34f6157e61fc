"""The wheel carries what rig reads at run time from outside its package in a checkout: the
fixtures, the firmware's description files and the chip's register header the harness is built
with, copied into rig/data (rig.paths.DATA). The metadata is in pyproject.toml."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
DATA = {"fixtures": "fixtures", "firmware/rig.xml": "firmware/rig.xml",
        "firmware/ins.toml": "firmware/ins.toml",
        "firmware/mpu6050_regs.h": "firmware/mpu6050_regs.h"}


class BuildWithData(build_py):
    def run(self):
        super().run()
        data = Path(self.build_lib) / "rig" / "data"
        for src, dst in DATA.items():
            target = data / dst
            target.parent.mkdir(parents=True, exist_ok=True)
            if (HERE / src).is_dir():
                shutil.copytree(HERE / src, target, dirs_exist_ok=True)
            else:
                shutil.copy2(HERE / src, target)


setup(cmdclass={"build_py": BuildWithData})
