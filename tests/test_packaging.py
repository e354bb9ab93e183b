"""Packaging and figure conventions: what ``pip install .`` ships (console script, every
subpackage, the models as package data, no ``studies``), the constraints file, the
shipped models found through importlib.resources, and every committed study figure in
the project's style with a vector PDF and a caption beside it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from irs_casadi.figures import plotting
from irs_casadi.surrogate import artefact as surrogate

REPO = Path(__file__).resolve().parents[1]

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

META = tomllib.loads((REPO / "pyproject.toml").read_text())


def test_pyproject_declares_the_console_script() -> None:
    assert META["project"]["scripts"]["irs-casadi"] == "irs_casadi.cli:main"
    # only irs_casadi is installed (no top-level 'studies' package in site-packages),
    # every subpackage of it, and the models folder mapped in as package data
    setup = META["tool"]["setuptools"]
    packages = setup["packages"]
    assert all(p.split(".")[0] == "irs_casadi" for p in packages)
    on_disk = {".".join(f.parent.relative_to(REPO).parts)
               for f in (REPO / "irs_casadi").rglob("__init__.py")}
    assert on_disk <= set(packages), f"add {sorted(on_disk - set(packages))} to pyproject"
    assert setup["package-dir"]["irs_casadi.models"] == "models"
    data = setup["package-data"]
    assert any((REPO / "models").glob(data["irs_casadi.models"][1]))
    assert any((REPO / "irs_casadi" / "figures").glob(data["irs_casadi.figures"][0]))


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_constraints_pin_every_dependency_within_its_range() -> None:
    from packaging.requirements import Requirement

    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[_norm(name)] = version
    deps = [Requirement(d) for d in META["project"]["dependencies"]]
    deps += [Requirement(d) for extra in META["project"]["optional-dependencies"].values()
             for d in extra]
    for req in deps:
        if req.marker is not None and not req.marker.evaluate():
            continue
        assert _norm(req.name) in pins, f"constraints.txt: no pin for {req.name}"
        version = pins[_norm(req.name)]
        assert req.specifier.contains(version, prereleases=True), \
            f"constraints.txt: {req.name}=={version} outside {req.specifier}"
    casadi = next(r for r in deps if r.name == "casadi")
    assert set(str(casadi.specifier).split(",")) == {">=3.8.2", "<3.9"}


def test_shipped_models_resolve_without_the_environment(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    monkeypatch.delenv(surrogate.MODELS_ENV, raising=False)
    root = surrogate.shipped_models_dir()
    assert root == surrogate.default_models_dir()
    assert (root / "README.md").is_file() and any(root.glob("*/sic.npz"))


def test_style_file_sets_the_ieee_format() -> None:
    import matplotlib as mpl

    rc = mpl.rc_params_from_file(str(plotting.style_path()), use_default_template=False)
    assert rc["font.size"] <= 9 and rc["savefig.dpi"] >= 300
    assert plotting.COLUMN_WIDTH_IN == {"single": 3.5, "double": 7.16}
    with plotting.paper_style():
        fig, _ = plotting.figure("single")
        assert fig.get_size_inches()[0] == pytest.approx(3.5)
        assert mpl.rcParams["font.family"] == ["serif"]
    looks = [tuple(str(s[k]) for k in ("color", "marker", "linestyle"))
             for s in plotting.SCHEME_STYLES.values()]
    for i in range(3):   # colour, marker and line style each differ between schemes
        assert len({look[i] for look in looks}) == len(looks)


FIGURES = sorted((REPO / "studies" / "results").glob("*/*.png"))


def test_there_are_committed_figures() -> None:
    assert len(FIGURES) >= 15


@pytest.mark.parametrize("png", FIGURES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_committed_figure_follows_the_style(png: Path) -> None:
    """PNG at 300 dpi of a column width, a vector PDF of that width; the notes of the
    study's data (failed runs, mixed gain sources) are in the caption file, not drawn."""
    import json

    from matplotlib.image import imread

    pdf = png.with_suffix(".pdf")
    assert pdf.is_file(), f"{pdf.name} missing: redraw with --from"
    data = png.parent / "data.json"
    notes = json.loads(data.read_text()).get("notes") if data.is_file() else None
    if notes:   # each note is in the caption of the figure it concerns
        text = " ".join(c.read_text() for c in png.parent.glob("*.caption.txt"))
        missing = [n for n in notes if n not in text]
        assert not missing, f"captions of {png.parent.name} lack the notes {missing}"
    width_px = imread(png).shape[1]
    assert width_px in (1050, 2148), f"{png.name}: {width_px} px is not 3.5 or 7.16 in, 300 dpi"
    box = re.search(rb"/MediaBox \[ *0 0 ([0-9.]+) ([0-9.]+) *\]", pdf.read_bytes())
    assert box, f"{pdf.name}: no page box"
    assert float(box.group(1)) == pytest.approx(width_px / 300 * 72, abs=0.5)
