"""
Every relative link of README.md and docs/ leads somewhere in the repository.

The project must contain what it cites: a link to a missing page, a missing
file or a heading that was renamed fails here, with the page and the link.
"""
import os
import re
import unicodedata

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')
_CODE = re.compile(r'```.*?```', re.DOTALL)


def _pages():
    docs = os.path.join(ROOT, 'docs')
    return [os.path.join(ROOT, 'README.md')] + sorted(
        os.path.join(docs, f) for f in os.listdir(docs) if f.endswith('.md'))


def anchor(heading: str) -> str:
    """Return the anchor GitHub gives a Markdown heading."""
    text = heading.strip().lower().replace('`', '')
    kept = []
    for ch in text:
        if ch in ' -_' or ch.isalnum():
            kept.append(ch)
        elif unicodedata.category(ch).startswith('L'):
            kept.append(ch)
    return ''.join(kept).replace(' ', '-')


def anchors(path: str) -> set:
    """Return the anchors of every heading of a Markdown file."""
    text = _CODE.sub('', open(path).read())
    return {anchor(m.group(1)) for m in re.finditer(r'^#+ (.*)$', text, re.MULTILINE)}


def test_anchor_rule():
    assert anchor('`reference`: trajectories on topic `reference`') == \
        'reference-trajectories-on-topic-reference'
    assert anchor('What it shows: linear against gain-scheduled PI') == \
        'what-it-shows-linear-against-gain-scheduled-pi'


def test_every_relative_link_resolves():
    broken = []
    for page in _pages():
        text = _CODE.sub('', open(page).read())
        for target in _LINK.findall(text):
            if re.match(r'^[a-z]+://', target) or target.startswith('mailto:'):
                continue
            path, _, frag = target.partition('#')
            dest = os.path.normpath(os.path.join(os.path.dirname(page), path)) if path \
                else page
            where = f'{os.path.relpath(page, ROOT)}: ({target})'
            if not os.path.exists(dest):
                broken.append(f'{where}: no such file')
            elif frag and dest.endswith('.md') and frag not in anchors(dest):
                broken.append(f'{where}: no heading with anchor #{frag}')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_every_docs_page_the_code_cites_exists():
    # a docstring or message naming docs/<page>.md must name a page the project has
    cited = re.compile(r'docs/([A-Za-z0-9_.-]+\.md)')
    missing = []
    for top in ('sma_control', 'sma_hw', 'sma_loop', 'test', 'bench', 'tools', 'launch'):
        for folder, _, files in os.walk(os.path.join(ROOT, top)):
            for name in files:
                if not name.endswith(('.py', '.sh')):
                    continue
                path = os.path.join(folder, name)
                for page in cited.findall(open(path, errors='replace').read()):
                    if not os.path.exists(os.path.join(ROOT, 'docs', page)):
                        missing.append(f'{os.path.relpath(path, ROOT)}: docs/{page}')
    assert not missing, 'citations of docs pages that do not exist:\n' + '\n'.join(missing)
