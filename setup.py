"""Package list for setuptools: the library plus the repo's `conf/` and `tasks/` folders, which
install as `ssm_imitation/conf` and `ssm_imitation/tasks` so an installed package finds them."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["ssm_imitation*"]) + ["ssm_imitation.conf", "ssm_imitation.tasks"],
    package_dir={"ssm_imitation.conf": "conf", "ssm_imitation.tasks": "tasks"},
)
