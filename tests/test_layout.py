"""The package's layers import one way only (README "Layout"); a new import against the flow fails here."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "tiresoil_jax"

# What each area may import from inside the package (besides itself and _version).
ALLOWED = {
    "_core": set(),
    "model_a": {"_core"},
    "model_b": {"_core"},
    "vehicle": {"_core", "model_a", "model_b"},
    "analysis": {"_core", "model_a", "model_b", "vehicle", "plots"},
    "reproduce": {"_core", "model_a", "model_b", "vehicle", "analysis", "plots"},
    "plots": set(),
    "_version": set(),
    "cli": {"_core", "model_a", "model_b", "vehicle", "analysis", "reproduce", "plots"},
}


def _area(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE).parts
    return parts[0].removesuffix(".py")


def _imported_areas(source: str, here: tuple[str, ...]) -> set[str]:
    """Top-level areas of tiresoil_jax that ``source`` imports, for a module in the folder ``here``."""
    areas = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[: len(here) - (node.level - 1)]) if node.level > 1 else list(here)
                target = base + (node.module.split(".") if node.module else [])
                names = [target] if target else [[alias.name] for alias in node.names]
            elif node.module and node.module.startswith("tiresoil_jax"):
                names = [node.module.split(".")[1:] or [alias.name for alias in node.names][:1]]
            else:
                continue
            areas.update(n[0] for n in names if n)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("tiresoil_jax."):
                    areas.add(alias.name.split(".")[1])
    return areas - {"_version", "__version__"}


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_follow_the_layers(path):
    area = _area(path)
    assert area in ALLOWED, f"{path}: area {area!r} is not in the README's layout"
    against = _imported_areas(path.read_text(), path.relative_to(PACKAGE).parts[:-1]) - ALLOWED[area] - {area}
    assert not against, f"{path.relative_to(PACKAGE)} imports {sorted(against)} against the layer order"


def test_the_check_sees_imports_against_the_flow():
    source = (
        "from ..vehicle._gear import thrust_lbf\n"
        "from .._core.units import FT_S_PER_KNOT\n"
        "from ._bekker import soil_forces\n"
        "import tiresoil_jax.analysis._sweep\n"
        "from tiresoil_jax.model_b._layer import elastic_soil\n"
        "def f():\n    from ..reproduce import _pi\n"
    )
    assert _imported_areas(source, ("model_a",)) == {
        "vehicle",
        "_core",
        "model_a",
        "analysis",
        "model_b",
        "reproduce",
    }
    assert _imported_areas("from .model_a._params import Tire\nfrom . import plots\n", ()) == {
        "model_a",
        "plots",
    }
