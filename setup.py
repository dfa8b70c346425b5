"""Build step that pyproject.toml cannot express: the repository's ``configs/`` (hyperparameter
files, the benchmark config, env configs) ship inside the package as ``flexsat_gym/configs/``,
so that ``flexsat train`` and ``flexsat benchmark`` work from a wheel install.  The files stay
single-sourced in ``configs/`` (a checkout reads them there)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

#: the files of configs/ that ship (relative to configs/)
SHIPPED = ("benchmark.yaml", "hyperparams/*.yml", "env/*.yaml", "spacecraft/*.yaml")


class BuildPyWithConfigs(build_py):
    def run(self):
        super().run()
        src = Path(__file__).resolve().parent / "configs"
        dst = Path(self.build_lib) / "flexsat_gym" / "configs"
        for pattern in SHIPPED:
            for f in src.glob(pattern):
                target = dst / f.relative_to(src)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, target)


setup(cmdclass={"build_py": BuildPyWithConfigs})
