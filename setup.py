"""Package discovery: the top-level folders become sub-packages of ``arthoi_bench``.

``methods/``, ``metrics/``, ``datasets/`` and ``reports/`` are installed as ``arthoi_bench.methods`` etc.,
never as top-level packages (a top-level ``datasets`` would shadow Hugging Face's library).
"""

from setuptools import find_packages, setup

MAPPED = ("methods", "metrics", "datasets", "reports")
packages = find_packages(include=["arthoi_bench", "arthoi_bench.*"])
package_dir = {"arthoi_bench": "arthoi_bench"}
for top in MAPPED:
    packages.append(f"arthoi_bench.{top}")
    packages += [f"arthoi_bench.{top}.{sub}" for sub in find_packages(top)]
    package_dir[f"arthoi_bench.{top}"] = top

setup(packages=packages, package_dir=package_dir, package_data={"arthoi_bench.reports": ["*.json"]})
