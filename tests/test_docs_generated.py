"""docs/parameters.md and the generated tables of docs/integration.md are what tools/gen_param_docs.py writes from
the nodes' declarations now, so the docs cannot drift from the code. After changing a parameter, a topic or an
endpoint of a node: `make docs` (or `python tools/gen_param_docs.py`), and commit the docs with the change."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from tool_module import tool_module

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def gen():
    """tools/gen_param_docs.py as a module (registered while the tests use it: its dataclasses need that)."""
    yield from tool_module('gen_param_docs')


def test_committed_docs_are_what_the_generator_writes_now(gen):
    for path, content in gen.expected_files(DOCS).items():
        assert path.read_text(encoding='utf-8') == content, (
            f'{path.relative_to(ROOT)} differs from what the nodes declare now: regenerate it with `make docs` '
            '(python tools/gen_param_docs.py) and commit it'
        )


def test_every_declared_parameter_of_every_graph_node_is_listed_with_its_default(gen):
    """Not only "the file equals the generator's output": the reference has a row for each parameter a node
    declares, with the value the node reports, so an empty or truncated rendering would fail too."""
    text = (DOCS / 'parameters.md').read_text(encoding='utf-8')
    nodes = gen.collect(tuple(gen.PARAMETER_NODES))
    assert len(nodes) == 5
    for declared in nodes.values():
        section = text.split(f'\n## {declared.name}\n', 1)[1].split('\n## ', 1)[0]
        assert len(declared.params) >= 10, declared.name  # every node has its rate/timeouts, road, vehicle ...
        for p in declared.params:
            row = f'| `{p.name}` | {p.type_name} | `{gen.yaml_literal(p.default)}` |'
            assert row in section, (declared.name, p.name)
    safety = nodes['safety'].param('odom_timeout')
    assert (safety.default, safety.lo, safety.hi) == (0.2, 0.001, 60.0)


def test_check_reports_a_drifted_file_and_how_to_regenerate_then_regenerating_fixes_it(gen, tmp_path, capsys):
    docs = tmp_path / 'docs'
    shutil.copytree(DOCS, docs)
    params = docs / 'parameters.md'
    row = '| `rate_hz` | double | `20.0` |'
    drifted = params.read_text(encoding='utf-8').replace(row, row.replace('20.0', '25.0'))
    assert drifted != params.read_text(encoding='utf-8')  # safety_node's rate_hz row was there to change
    params.write_text(drifted, encoding='utf-8')
    assert gen.main(['--check', '--docs', str(docs)]) == 1
    err = capsys.readouterr().err
    assert str(params) in err and 'make docs' in err
    assert params.read_text(encoding='utf-8') == drifted  # --check writes nothing
    assert gen.main(['--docs', str(docs)]) == 0
    assert gen.main(['--check', '--docs', str(docs)]) == 0
    assert params.read_text(encoding='utf-8') == (DOCS / 'parameters.md').read_text(encoding='utf-8')


def test_a_missing_generated_block_is_an_error_naming_the_markers(gen, tmp_path, capsys):
    docs = tmp_path / 'docs'
    shutil.copytree(DOCS, docs)
    integration = docs / 'integration.md'
    text = integration.read_text(encoding='utf-8')
    integration.write_text(text.replace('<!-- end generated:io-ebd_node -->', ''), encoding='utf-8')
    assert gen.main(['--check', '--docs', str(docs)]) == 2
    err = capsys.readouterr().err
    assert 'io-ebd_node' in err and '<!-- generated:NAME -->' in err
