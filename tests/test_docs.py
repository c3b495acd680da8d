"""The documentation: the site builds with warnings as errors, and the
README's library example runs as printed.

The site (``mkdocs.yml``, ``docs/``) is built exactly as ``make docs`` does,
``mkdocs build --strict``, into a temporary folder: a broken link or anchor,
a missing page or an API object that mkdocstrings cannot find fails it. The
README's first ``python`` code block is executed as it stands.
"""
from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
BUILD_TIMEOUT_S = 300
#: Objects the API reference must carry (the anchors mkdocstrings gives them).
API_OBJECTS = ("esm.params", "esm.model", "esm.manifold", "esm.manifold.load_or_build", "planner.road",
               "planner.road.load_road", "planner.road.obstacles", "planner.search.Planner", "planner.search.Plan",
               "planner.drive.drive", "planner.drive.drive_scenario", "planner.drive.DriveResult", "planner.plant",
               "planner.tracking", "planner.export", "planner.export.write_exports", "ocp.optimize.solve",
               "ocp.result", "ocp.sweep")
README_MAX_LINES = 160


def _readme() -> Path:
    return ROOT / "README.md"


#: What the build needs: mkdocs, mkdocstrings with its Python handler, the theme.
DOCS_MODULES = ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python", "material")


def _missing_docs_packages() -> list[str]:
    missing = []
    for name in DOCS_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:                 # the parent of a dotted name is absent
            found = False
        if not found:
            missing.append(name)
    return missing


def test_site_builds_strict(tmp_path):
    missing = _missing_docs_packages()
    if missing:
        pytest.skip(f"the docs packages are not installed ({', '.join(missing)}): pip install -e '.[docs]'")
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")      # Material's end-of-life banner
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                          str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    assert run.returncode == 0, f"mkdocs build --strict failed:\n{run.stdout[-3000:]}\n{run.stderr[-6000:]}"
    assert "WARNING" not in run.stderr, run.stderr[-6000:]
    for page in ("index.html", "model/index.html", "roads/index.html", "planner/index.html", "ocp/index.html",
                 "sweeps/index.html", "performance/index.html", "formats/index.html", "obstacles/index.html",
                 "api/index.html"):
        assert (site / page).is_file(), page
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    absent = [name for name in API_OBJECTS if f'id="{name}"' not in api]
    assert not absent, f"not in the API reference: {absent}"
    formats = (site / "formats" / "index.html").read_text(encoding="utf-8")
    assert "mass_kg" in formats and "--8&lt;--" not in formats         # the shipped files were included


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def test_readme_library_example_runs(manifold, tmp_path, monkeypatch):
    """The README's library example, executed as printed (the session's
    manifold fixture has already built the ESM into the private cache, where
    the example's ``load_or_build`` finds it)."""
    readme = _readme()
    blocks = _python_blocks(readme.read_text(encoding="utf-8"))
    assert blocks, f"{readme.name} has no python code block"
    code = blocks[0]
    assert len([line for line in code.splitlines() if line.strip()]) <= 12, "the example is about 10 lines"
    assert 'load_road("uturn")' in code, "the example drives the uturn track"
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    namespace: dict = {"__name__": "readme_example"}
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(readme), "exec"), namespace)
    result = namespace["result"]
    assert result.status == "finished" and result.completed and result.on_road
    assert 10.0 < result.finish_time_s < 12.5
    assert out.getvalue().startswith("finished ")


def _github_slug(heading: str) -> str:
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", page.read_text(encoding="utf-8"), flags=re.MULTILINE | re.DOTALL)
    slugs = {_github_slug(m) for m in re.findall(r"^#{1,6} (.+)$", text, flags=re.MULTILINE)}
    return slugs | set(re.findall(r'<a id="([^"]+)"', text))


def test_readme_links_and_length():
    """The README fits on a few screens, keeps the two commands first, and
    its relative links reach existing files and headings (by GitHub's
    heading anchors, where the README is read)."""
    readme = _readme()
    text = readme.read_text(encoding="utf-8")
    assert text.startswith("```\nmake demo\nmake test\n```\n")
    assert len(text.splitlines()) <= README_MAX_LINES
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        path, _, anchor = link.partition("#")
        target = ROOT / path if path else readme        # '#heading': a heading of the README itself
        assert target.is_file(), f"{readme.name}: {link}: no such file"
        if anchor:
            assert anchor in _anchors(target), f"{readme.name}: {link}: no such heading"
