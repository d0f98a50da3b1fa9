"""Relative links in the README and docs/ resolve.

Each points to a file that exists, and each link into a Markdown page's section names one of
its headings (GitHub's anchor for it).
"""

import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PAGES = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
LINK = re.compile(r'\]\(([^)\s]+)\)')


def anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')


def headings(page: pathlib.Path) -> set:
    lines = page.read_text(encoding='utf-8').splitlines()
    return {anchor(line.lstrip('#')) for line in lines if re.match(r'#{1,6} ', line)}


def relative_links(page: pathlib.Path) -> list:
    targets = LINK.findall(page.read_text(encoding='utf-8'))
    return [target for target in targets if not re.match(r'[a-z]+:', target)]


def test_anchor_follows_githubs_rule():
    assert anchor("The main job's chain on three seeds: `cap_unsolved`") == \
        'the-main-jobs-chain-on-three-seeds-cap_unsolved'
    assert anchor('Goals that cannot be reached any more: `end_at_dead_end`, `lost_goals_after`') \
        == 'goals-that-cannot-be-reached-any-more-end_at_dead_end-lost_goals_after'


@pytest.mark.parametrize('page', PAGES, ids=lambda page: page.name)
def test_relative_links_resolve(page):
    assert relative_links(page) or page.name != 'README.md'
    for target in relative_links(page):
        path, _, section = target.partition('#')
        linked = (page.parent / path).resolve() if path else page
        assert linked.exists(), f'{page.name} links to {target}, which does not exist'
        if section and linked.suffix == '.md':
            assert section in headings(linked), \
                f'{page.name} links to {target}: no such heading in {linked.name}'
