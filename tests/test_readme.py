"""The README's results tables are the summaries under results/, not figures typed by hand."""

import re

import pytest

from tools import readme_tables

pytestmark = pytest.mark.repo


@pytest.mark.parametrize("path", [readme_tables.README, readme_tables.DOCS_RESULTS], ids=str)
def test_every_results_table_is_made_from_results(path):
    text = path.read_text()
    assert readme_tables.check(text, path) == [], "run python -m tools.readme_tables --write"


def test_an_edited_figure_is_caught():
    path = readme_tables.DOCS_RESULTS
    text = path.read_text()
    # the main policy's time with its first decimal changed
    edited = re.sub(
        r"(\| learned \(the main policy\) \| \d+\.)(\d)",
        lambda m: m[1] + str((int(m[2]) + 1) % 10),
        text,
        count=1,
    )
    assert edited != text
    assert readme_tables.check(edited, path) == ["hallway"]
    with pytest.raises(SystemExit, match="no <!-- table:hallway -->"):
        readme_tables.write(text.replace("<!-- table:hallway -->", ""), path)


def test_readme_is_a_front_door():
    assert len(readme_tables.README.read_text().splitlines()) <= 350
