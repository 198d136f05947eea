"""Map the design card's top-level folders onto one import namespace, ``ofs_mission``.

``geo/`` installs as ``ofs_mission.geo`` and so on, so nothing shadows the unrelated PyPI
packages called ``geo``, ``adapters``, ``recon`` or ``sitl``. Sub-packages are found automatically.
"""

from setuptools import find_packages, setup

SUBPACKAGE_DIRS = ("geo", "adapters", "sitl", "quality", "recon")


def _packages() -> tuple[list[str], dict[str, str]]:
    packages = ["ofs_mission"] + [f"ofs_mission.{p}" for p in find_packages("ofs_mission")]
    package_dir = {"ofs_mission": "ofs_mission"}
    for folder in SUBPACKAGE_DIRS:
        name = f"ofs_mission.{folder}"
        package_dir[name] = folder
        packages += [name] + [f"{name}.{p}" for p in find_packages(folder)]
    return packages, package_dir


PACKAGES, PACKAGE_DIR = _packages()
setup(packages=PACKAGES, package_dir=PACKAGE_DIR)
