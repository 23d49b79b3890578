"""What pyproject.toml cannot declare: the wheel's copy of generated/ and the check that it is current.

The checkout keeps its generated models in generated/ (committed, beside codegen/); a wheel
carries them as package data in bipedsim/generated_models/ (package_dir maps the one onto the
other), so an installed bipedsim finds them whatever the working directory.  codegen/ stays in
the checkout and the sdist: a top-level `codegen` module in site-packages would collide.
A wheel is built only from a generated/ that matches its codegen sources (the runtime's own
staleness check, loaded on its own: it needs only the standard library).
"""

import importlib.util
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildPy(build_py):
    def run(self):
        if not getattr(self, "editable_mode", False):  # `pip install -e .` must work on a stale tree: make codegen
            spec = importlib.util.spec_from_file_location("_bipedsim_generated", HERE / "bipedsim" / "generated.py")
            generated = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(generated)
            for name in generated.model_names():
                generated.check_current(name)  # StaleModelError: run `make codegen` before building
        super().run()


setup(
    packages=[*find_packages(include=["bipedsim", "bipedsim.*"]), "bipedsim.generated_models"],
    package_dir={"bipedsim.generated_models": "generated"},
    cmdclass={"build_py": BuildPy},
    options={"build": {"build_base": "build/setuptools"}},  # build/lib/ is the runtime's library cache
)
