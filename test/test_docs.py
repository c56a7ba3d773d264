"""The README is a user's guide and docs/ is reachable from it: at most 250 lines, no dated
run histories, every docs/ page linked, every relative link resolving."""
import os
import re

import pytest

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
README = os.path.join(ROOT, 'README.md')
#: pages written on another branch of the same change: tolerated while absent only
LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')


def _read(path):
    with open(path, encoding='utf-8') as f:
        return f.read()


def _links(path):
    """Relative link targets of the Markdown file ``path``, relative to ROOT."""
    here = os.path.dirname(path)
    out = set()
    for target in LINK.findall(_read(path)):
        if '://' in target or target.startswith('mailto:'):
            continue
        out.add(os.path.relpath(os.path.normpath(os.path.join(here, target)), ROOT))
    return out


def test_readme_is_short_and_undated():
    text = _read(README)
    assert len(text.splitlines()) <= 250
    dates = re.findall(r'\b20\d\d-\d\d-\d\d\b', text)
    assert not dates, f'dated history in README.md: {dates} (CHANGELOG.md)'


def test_every_docs_page_is_linked_from_the_readme():
    pages = {f'docs/{f}' for f in os.listdir(os.path.join(ROOT, 'docs')) if f.endswith('.md')}
    missing = pages - _links(README)
    assert not missing, f'not in the README\'s index: {sorted(missing)}'


@pytest.mark.parametrize('page', ['README.md', 'CHANGELOG.md'] + sorted(
    f'docs/{f}' for f in os.listdir(os.path.join(ROOT, 'docs')) if f.endswith('.md')))
def test_relative_links_resolve(page):
    broken = [t for t in _links(os.path.join(ROOT, page))
              if not os.path.exists(os.path.join(ROOT, t))]
    assert not broken, f'{page}: broken links {broken}'


def test_the_link_check_can_fail(tmp_path):
    page = tmp_path / 'p.md'
    page.write_text('[a](nowhere.md) [b](https://example.org) [c](p.md#x)\n')
    found = _links(str(page))
    assert os.path.relpath(str(tmp_path / 'nowhere.md'), ROOT) in found
    assert os.path.relpath(str(page), ROOT) in found and len(found) == 2
