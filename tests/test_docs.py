"""The documentation: the API reference builds from the docstrings (docs/api.md), every relative link
and every cited file exists, and the docs speak in the project's own words."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md", ROOT / "models" / "README.md"]

#: Modules whose API page must exist (the façade, the front door, the data and the site).
MAIN_MODULES = [
    "markeropt",
    "markeropt.placement.solve",
    "markeropt.placement.result",
    "markeropt.site.site",
    "markeropt.site.visibility",
    "markeropt.model.scenario",
    "markeropt.io.scenario_file",
    "markeropt.coverage.evaluate",
]


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans (where ``](`` is not a link)."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def _links(path: Path):
    for target in re.findall(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", _prose(path.read_text(encoding="utf-8"))):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # http:, mailto:, anchors within the page
        yield target


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """The API reference, built by docs/build_api.py and published where docs/api.md says a user
    opens it: docs/_build/api/index.html (git ignores it; a CI run leaves it there)."""
    pytest.importorskip("pdoc")
    out = tmp_path_factory.mktemp("api")
    run = subprocess.run([sys.executable, str(ROOT / "docs" / "build_api.py"), "-o", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    _publish(out, ROOT / "docs" / "_build" / "api")
    return out


def _publish(src: Path, dest: Path) -> None:
    """Copy the built pages to ``dest`` whole: under a lock (test workers may build at once), into a
    sibling folder first, then swapped in, so a reader never sees half a reference."""
    import fcntl
    import shutil

    dest.parent.mkdir(parents=True, exist_ok=True)
    with open(dest.parent / ".api.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        fresh, old = dest.with_name(dest.name + ".new"), dest.with_name(dest.name + ".old")
        for p in (fresh, old):
            shutil.rmtree(p, ignore_errors=True)
        shutil.copytree(src, fresh)
        if dest.exists():
            dest.rename(old)
        fresh.rename(dest)
        shutil.rmtree(old, ignore_errors=True)


@pytest.mark.slow
def test_api_reference_lands_where_the_docs_say(api):
    index = ROOT / "docs" / "_build" / "api" / "index.html"  # pdoc's redirect to the package's page
    assert index.is_file() and (ROOT / "docs" / "_build" / "api" / "markeropt.html").stat().st_size > 1000
    assert "docs/_build/api/index.html" in (ROOT / "docs" / "api.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("module", MAIN_MODULES)
def test_api_reference_has_a_page_per_main_module(api, module):
    page = api.joinpath(*module.split(".")).with_suffix(".html")
    assert page.is_file(), f"no API page for {module}"
    assert page.stat().st_size > 1000


def test_api_reference_documents_solve_placement(api):
    import markeropt.placement.solve as solve

    html = api.joinpath("markeropt", "placement", "solve.html").read_text(encoding="utf-8")
    assert 'id="solve_placement"' in html
    first = solve.solve_placement.__doc__.strip().splitlines()[0]
    words = [w for w in re.findall(r"[A-Za-z]{5,}", first)][:4]
    assert words and all(w in html for w in words), "the docstring of solve_placement is not on its page"


def test_api_reference_documents_every_module(api):
    import importlib.util
    import pkgutil

    spec = importlib.util.find_spec("markeropt")
    missing = [m.name for m in pkgutil.walk_packages(spec.submodule_search_locations, prefix="markeropt.")
               if not m.name.endswith("__main__") and not api.joinpath(*m.name.split(".")).with_suffix(".html").is_file()]
    assert not missing


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_existing_files(doc):
    broken = []
    for target in _links(doc):
        file = target.split("#", 1)[0]
        if file and not (doc.parent / file).exists():
            broken.append(target)
    assert not broken, f"{doc.relative_to(ROOT)}: broken links {broken}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_cite_existing_package_files(doc):
    """A ``markeropt/…/x.py`` path named in a page exists (the package is reorganised now and then)."""
    text = doc.read_text(encoding="utf-8")
    missing = sorted({p for p in re.findall(r"\bmarkeropt/[\w/]+\.py\b", text) if not (ROOT / p).is_file()})
    assert not missing, f"{doc.relative_to(ROOT)} names files that do not exist: {missing}"


def test_docs_speak_in_the_projects_own_words():
    offenders = [str(d.relative_to(ROOT)) for d in DOCS if re.search(r"\bSPEC\b", d.read_text(encoding="utf-8"))]
    assert not offenders, f"pages that cite SPEC instead of the project's own reference pages: {offenders}"


def test_pages_cited_by_the_code_exist():
    """Every ``docs/….md`` a docstring or comment of the package cites is a page of docs/."""
    cited = set()
    for py in (ROOT / "markeropt").rglob("*.py"):
        cited |= set(re.findall(r"\bdocs/[\w/]+\.md\b", py.read_text(encoding="utf-8")))
    missing = sorted(p for p in cited if not (ROOT / p).is_file())
    assert not missing


def test_no_file_names_a_folder_of_one_machine():
    """Commands, results and notebooks name paths relative to the repository (``python -m …``).
    Mutation guarded: a benchmark writing its results with the absolute path it ran in."""
    bad = []
    for top in ("benchmarks", "research", "docs", "examples", "models", "markeropt", "tests"):
        for p in (ROOT / top).rglob("*"):
            if p.is_file() and p.suffix in {".py", ".md", ".json", ".ipynb", ".toml", ".txt", ".yaml", ".csv"} \
                    and "__pycache__" not in p.parts and "_build" not in p.parts:
                if re.search(r"/(work|root|home)/[A-Za-z]", p.read_text(encoding="utf-8", errors="replace")):
                    bad.append(str(p.relative_to(ROOT)))
    assert not bad, bad


def test_ci_runs_the_readme_test_command_as_written():
    # CI's last line is README's second command, character for character, with no environment added
    block = ROOT.joinpath("README.md").read_text().split("```bash\n", 1)[1].split("```", 1)[0].splitlines()
    ci = [ln for ln in ROOT.joinpath(".ci", "run").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert ci[-1] == block[1]
    assert not any(ln.startswith("export ") for ln in ci)
