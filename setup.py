"""DroneShield-AI: probabilistic multi-sensor multi-target tracking for counter-drone work.

The repository root reads as the pipeline (``core/``, ``sim/``, ``sensors/``,
``tracking/``, ``fusion/``, ``intent/``, ``swarm/``, ``droneshield/``); this file
maps those folders into the single ``droneshield`` namespace.
"""
from setuptools import find_packages, setup

LAYERS = ["core", "sim", "sensors", "tracking", "fusion", "intent", "swarm"]

packages, package_dir = [], {}
for top, folder in [("droneshield", "droneshield")] + [(f"droneshield.{x}", x) for x in LAYERS]:
    packages.append(top)
    package_dir[top] = folder
    # Sub-packages are discovered so that adding a folder with __init__.py is enough.
    for sub in find_packages(folder):
        packages.append(f"{top}.{sub}")
        package_dir[f"{top}.{sub}"] = f"{folder}/{sub.replace('.', '/')}"

CORE = [
    "numpy>=1.24,<3",
    "scipy>=1.10,<2",
    "filterpy>=1.4.5,<3",
    "gtsam>=4.2,<5",
    "cvxpy>=1.4,<2",
    "pymap3d>=3.0,<4",
    "jsonschema>=4.17,<5",
    "tqdm>=4.60,<5",
    "pyyaml>=6.0,<7",
]
EXTRAS = {
    # torch: a range that the local 2.13.0 CPU wheel satisfies, so pip never
    # reaches for a multi-GB CUDA build once `torch==2.13.0` is installed.
    "ml": ["torch>=2.3,<2.15", "torch_geometric>=2.5,<3"],
    "viz": ["open3d>=0.18,<1", "matplotlib>=3.7,<4"],
    "bench": ["stonesoup>=1.2,<2", "pandas>=2.0,<4"],
    "dev": ["pytest>=7,<10", "hypothesis>=6.80,<7", "ruff>=0.4,<1"],
}
EXTRAS["all"] = sorted({r for k in ("ml", "viz", "bench") for r in EXTRAS[k]})

setup(
    name="droneshield-ai",
    version="0.1.0",
    description="Counter-drone situational awareness: multi-sensor multi-target tracking, "
    "threat fusion, intent and swarm analysis.",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    python_requires=">=3.10",
    packages=packages,
    package_dir=package_dir,
    package_data={"droneshield.core": ["schemas/*.json"], "droneshield.sim": ["scenarios/*.yaml"]},
    include_package_data=True,
    install_requires=CORE,
    extras_require=EXTRAS,
    entry_points={"console_scripts": ["droneshield=droneshield.cli:main"]},
)
