"""Which packages the distribution installs, and under which names (the rest is in pyproject.toml).

The repository's ``validation/`` folder is installed as ``whitted_plugin.validation``: a top-level
package called ``validation`` would collide with any other project's in a shared site-packages
(Blender's, where the add-on installs this project's wheel). ``package_dir`` maps the name onto
the folder, for a wheel and for an editable install alike.
"""

import os
import shutil

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

VALIDATION = "whitted_plugin.validation"


class CleanBuildPy(build_py):
    """Build a wheel from an empty build folder: setuptools reuses ``build/lib``, and modules removed
    or renamed since the last build (a top-level ``validation/``) would otherwise ship again."""

    def run(self):
        if not getattr(self, "editable_mode", False) and os.path.isdir(self.build_lib):
            shutil.rmtree(self.build_lib)
        super().run()


packages = find_packages(include=["whitted_plugin", "whitted_plugin.*"])
packages += [VALIDATION + p[len("validation"):] for p in find_packages(include=["validation", "validation.*"])]

setup(packages=packages, package_dir={VALIDATION: "validation"}, cmdclass={"build_py": CleanBuildPy})
