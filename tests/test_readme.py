"""The README's results tables are the summaries under results/, not figures typed by hand."""

import re

import pytest

from tools import readme_tables


def test_every_results_table_in_the_readme_is_made_from_results():
    text = readme_tables.README.read_text()
    assert readme_tables.check(text) == [], "run python -m tools.readme_tables --write"


def test_an_edited_figure_is_caught():
    text = readme_tables.README.read_text()
    # the main policy's time with its first decimal changed
    edited = re.sub(
        r"(\| learned \(the main policy\) \| \d+\.)(\d)",
        lambda m: m[1] + str((int(m[2]) + 1) % 10),
        text,
        count=1,
    )
    assert edited != text
    assert readme_tables.check(edited) == ["hallway"]
    with pytest.raises(SystemExit, match="no <!-- table:hallway -->"):
        readme_tables.write(text.replace("<!-- table:hallway -->", ""))


def test_readme_is_a_front_door():
    assert len(readme_tables.README.read_text().splitlines()) <= 350
