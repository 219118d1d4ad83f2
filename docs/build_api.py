"""Build the API reference of markeropt from its docstrings with pdoc (docs/api.md).

    python docs/build_api.py                 # into docs/_build/api
    python docs/build_api.py -o DIR          # elsewhere

Every module of the package is named to pdoc: a package's ``__all__`` lists its public functions and
classes, so ``pdoc markeropt`` alone would document the façade and hide the submodules.
"""
from __future__ import annotations

import argparse
import pkgutil
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def modules(package: str = "markeropt") -> list[str]:
    """Every module of ``package`` (imported lazily: only their names are read here)."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    out = [package]
    for info in pkgutil.walk_packages(spec.submodule_search_locations, prefix=package + "."):
        if info.name.rsplit(".", 1)[-1] != "__main__":
            out.append(info.name)
    return out


def build(output: Path) -> Path:
    """Write the HTML reference into ``output``; returns it."""
    import pdoc

    pdoc.render.configure(docformat="numpy", search=True, show_source=True)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*has already been added.*")  # a package walk repeats its submodules
        pdoc.pdoc(*modules(), output_directory=Path(output))
    return Path(output)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "docs" / "_build" / "api")
    out = build(ap.parse_args(argv).output)
    print(f"API reference: {out / 'index.html'}")


if __name__ == "__main__":
    main()
