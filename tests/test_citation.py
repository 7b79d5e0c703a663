"""CITATION.cff: the keys CFF 1.2.0 requires and GitHub's "Cite this repository" reads, in step
with the package (version, license), citing the Soft Q-Learning paper."""

from pathlib import Path

import yaml

import skilltransfer

CFF = Path(__file__).resolve().parent.parent / "CITATION.cff"


def test_citation_file_is_cff_and_matches_the_package():
    data = yaml.safe_load(CFF.read_text())
    assert data["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors", "date-released", "repository-code"):
        assert data[key], key
    assert all("name" in a or "family-names" in a for a in data["authors"])
    assert str(data["version"]) == skilltransfer.__version__
    assert data["license"] == "MIT"  # LICENSE and pyproject's license
    (sql,) = data["references"]
    assert sql["title"] == "Reinforcement Learning with Deep Energy-Based Policies"
    assert [a["family-names"] for a in sql["authors"]][0] == "Haarnoja" and sql["year"] == 2017
