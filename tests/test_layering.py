"""The import graph points one way (DEVELOPERS layout): core imports no layer;
sim, sensors, tracking import only core; fusion, intent, swarm import core and
tracking; only droneshield/ imports everything. The tracker never needs torch."""
import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAYERS = ["core", "sim", "sensors", "tracking", "fusion", "intent", "swarm"]
ALLOWED = {
    "core": set(),
    "sim": {"core"},
    "sensors": {"core"},
    "tracking": {"core"},
    "fusion": {"core", "tracking"},
    "intent": {"core", "tracking"},
    "swarm": {"core", "tracking"},
}


def _imported_layers(path: pathlib.Path, layer: str):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel_depth = len(path.relative_to(ROOT / layer).parts) - 1  # package depth inside the layer
    found = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level and node.level > rel_depth + 1:
                # relative import reaching above the layer: `from ..tracking import x`
                names = ["droneshield." + (node.module or "")]
            elif node.level == 0 and node.module:
                names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "droneshield" and len(parts) > 1:
                found.add(parts[1] if parts[1] in LAYERS else "droneshield")
            elif parts[0] == "droneshield":
                found.add("droneshield")
            elif parts[0] in LAYERS:
                found.add(parts[0])
    found.discard(layer)
    return found


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_imports_point_one_way(layer):
    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        extra = _imported_layers(path, layer) - ALLOWED[layer]
        if extra:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(extra)}")
    assert not bad, "layering violated:\n" + "\n".join(bad)


def test_tracking_and_cli_track_never_import_torch():
    code = (
        "import sys, droneshield.tracking, droneshield.core, droneshield.cli as c;"
        "c.build_parser('track');"
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_simulator_and_tracker_run_with_the_core_dependencies_alone():
    """An integrator installs `droneshield-ai` without extras: no torch, PyG, open3d, matplotlib, stonesoup, pandas."""
    code = r"""
import sys, importlib.abc
BLOCKED = {"torch", "torch_geometric", "open3d", "matplotlib", "stonesoup", "pandas"}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is an extra and is blocked in this test")
sys.meta_path.insert(0, Block())
from droneshield.sim.scenario import load_scenario, simulate
from droneshield.tracking import track_file
from droneshield.core import formats
import io
sim = simulate(load_scenario("passive-only").with_duration(15.0), seed=5)
snaps = track_file(sim.site, sim.detections)
buf = io.StringIO(); formats.write_tracks(buf, snaps)
assert any(s.status == "confirmed" for s in snaps), "no confirmed track"
print(len(snaps))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
