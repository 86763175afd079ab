"""docs/INTERFACES.md documents what the code defines.

Every topic, every event kind and the fields the nodes write, every scenario key, the message
layouts; its examples load; the section citations in the repo point at sections that exist.
Pure: reads files, starts no node.
"""

import ast
import json
import os
from pathlib import Path
import re

from cdpr_msgs_py import (
    collision_state, events, managed_cables, names, qos, residuals, scenario, start_gate
)
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
DOC_PATH = REPO / 'docs' / 'INTERFACES.md'
SKIPPED_DIRS = {'.venv', '.git', 'runs', 'build', 'install', 'log', '.hypothesis',
                '__pycache__', 'recordings', '.pytest_cache'}

pytestmark = pytest.mark.skipif(not DOC_PATH.is_file(),
                                reason='docs/INTERFACES.md is not installed with the package')


@pytest.fixture(scope='module')
def doc() -> str:
    return DOC_PATH.read_text(encoding='utf-8')


def section(doc: str, number: str) -> str:
    """Return the text of section ``number`` ('7', '8.2').

    From its heading to the next heading of the same or a higher level.
    """
    level = '#' * (number.count('.') + 2)
    match = re.search(rf'^{level} {re.escape(number)}[. ]', doc, re.MULTILINE)
    assert match, f'docs/INTERFACES.md has no section {number}'
    rest = doc[match.end():]
    end = re.search(rf'^#{{2,{len(level)}}} ', rest, re.MULTILINE)
    return rest[:end.start()] if end else rest


def table_row(text: str, key: str) -> str:
    """Return the table row of ``text`` whose first cell is `key`."""
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
        if line.lstrip().startswith('|') and cells and cells[0] == f'`{key}`':
            return line
    raise AssertionError(f'no table row for `{key}`')


def short_type(type_string: str) -> str:
    package, _, name = type_string.split('/')
    return f'{package}/{name}'


def code_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf'^```{language}\n(.*?)^```', text, re.MULTILINE | re.DOTALL)


def test_every_topic_has_a_row_with_its_type(doc):
    topics = section(doc, '2')
    for spec in names.TOPICS:
        row = table_row(topics, names.full_name(spec.name))
        assert short_type(spec.type) in row, f'{spec.name}: type {spec.type} not in its row'


def test_every_topic_name_constant_is_documented(doc):
    constants = {key: value for key, value in vars(names).items()
                 if key.isupper() and isinstance(value, str) and '/' in value
                 and '/msg/' not in value}
    assert {'CABLES_MEASURED', 'LOCKSTEP_READY', 'TENSION_SENSORS_STATUS'} <= set(constants)
    for key, value in constants.items():
        assert f'`{names.full_name(value)}`' in doc or f'{value}`' in doc, \
            f'names.{key} = {value!r} is not in docs/INTERFACES.md'


def test_every_qos_profile_is_documented(doc):
    qos_section = section(doc, '4')
    profiles = {'STREAM': qos.STREAM, 'STREAM_LATEST': qos.STREAM_LATEST,
                'STREAM_BEST_EFFORT': qos.STREAM_BEST_EFFORT, 'COMMAND': qos.COMMAND,
                'STATE': qos.STATE, 'DIAGNOSTICS': qos.DIAGNOSTICS, 'CLOCK': qos.CLOCK,
                'READY': start_gate.READY_QOS}
    for key, profile in profiles.items():
        cells = [cell.strip() for cell in table_row(qos_section, key).strip('| ').split('|')]
        assert cells[1] == profile.reliability.name, f'{key}: reliability'
        assert cells[2].startswith(f'KEEP_LAST {profile.depth}'), f'{key}: depth'
        assert cells[3] == profile.durability.name, f'{key}: durability'
    for spec in names.TOPICS:
        assert spec.qos.upper() in table_row(section(doc, '2'), names.full_name(spec.name)), \
            f'{spec.name}: QoS {spec.qos} not in its row'


def _emitted_events() -> dict[str, set[str]]:
    """Return {kind: keyword fields} of every make_event / emit call with a literal kind.

    The calls are searched in the packages' modules (tests left out).
    """
    emitted: dict[str, set[str]] = {}
    for path in sorted(REPO.glob('cdpr_*/cdpr_*/*.py')):
        tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or not node.args:
                continue
            function = node.func
            name = function.attr if isinstance(function, ast.Attribute) else getattr(
                function, 'id', '')
            kind = node.args[0]
            if name in ('make_event', 'emit') and isinstance(kind, ast.Constant) \
                    and isinstance(kind.value, str):
                fields = emitted.setdefault(kind.value, set())
                fields.update(keyword.arg for keyword in node.keywords if keyword.arg)
    return emitted


def test_every_event_kind_and_its_fields_are_documented(doc):
    kinds = section(doc, '7.1')
    emitted = _emitted_events()
    assert emitted, 'no make_event call found in the packages'
    assert set(emitted) <= set(events.EVENT_KINDS), \
        f'events emitted but not in the schema: {set(emitted) - set(events.EVENT_KINDS)}'
    for kind in events.EVENT_KINDS:
        row = table_row(kinds, kind)
        for field in set(events.EVENT_FIELDS[kind]) | emitted.get(kind, set()):
            assert f'`{field}`' in row, f'{kind}: field {field} not in its row'


def test_event_examples_follow_the_schema(doc):
    blocks = code_blocks(section(doc, '7'), 'json')
    assert blocks
    lines = [line for block in blocks for line in block.splitlines() if line.strip()]
    for line in lines:
        events.validate_event(json.loads(line))


def test_every_scenario_key_and_choice_is_documented(doc):
    groups = (('8.1', scenario.SCENARIO_KEYS), ('8.2', scenario.CONTACT_KEYS),
              ('8.4', scenario.SENSOR_FAULT_KEYS))
    for number, keys in groups:
        text = section(doc, number)
        for key in keys:
            table_row(text, key)
    scenario_text = section(doc, '8')
    for choice in (*scenario.HAND_MODELS, *scenario.SENSOR_FAULT_KINDS,
                   *scenario.MANAGEMENT_MODES):
        assert f'`{choice}`' in scenario_text, f'scenario value {choice!r} not documented'
    assert f'{scenario.DEFAULT_BODY_STIFFNESS_N_PER_M:.0f}' in scenario_text
    assert f'{scenario.DEFAULT_HAND_DAMPING_N_S_PER_M:.0f}' in scenario_text
    assert f'{scenario.DEFAULT_SPIKE_INTERVAL_S:g}' in scenario_text


def test_scenario_example_loads(doc):
    (block,) = code_blocks(section(doc, '8.5'), 'yaml')
    loaded = scenario.scenario_from_mapping(yaml.safe_load(block))
    assert {contact.hand for contact in loaded.collisions} == set(scenario.HAND_MODELS)
    assert loaded.sensor_faults


def test_message_layouts_are_documented(doc):
    layout = section(doc, '3.3')
    for label, size in residuals.LAYOUT:
        assert re.search(rf'\| `{label}` \| {size} \|', layout), f'residuals {label} ({size})'
    state = section(doc, '3.4')
    assert f'`{collision_state.STATUS_NAME}`' in state
    for key in collision_state.VALUE_KEYS + collision_state.MANAGEMENT_KEYS:
        table_row(state, key)
    for member in (*collision_state.Phase, *collision_state.Severity):
        assert f'{int(member)} `{member.label}`' in layout, f'code of {member!r}'
    managed = section(doc, '3.5')
    assert f'`{managed_cables.STATUS_PREFIX}<n>`' in managed
    for key in managed_cables.VALUE_KEYS:
        assert f'`{key}`' in managed, f'managed cables key {key}'


def _repo_texts():
    """Yield (path, text) of the repo's Python, Markdown and YAML files.

    Caches, venv and runs are left out.
    """
    for folder, dirs, files in os.walk(REPO):
        dirs[:] = [name for name in dirs if name not in SKIPPED_DIRS]
        for name in files:
            if name.endswith(('.py', '.md', '.yaml')):
                path = Path(folder) / name
                yield path, path.read_text(encoding='utf-8', errors='replace')


def test_section_citations_point_at_existing_sections(doc):
    headings = set(re.findall(r'^#{2,} (\d+(?:\.\d+)*)[. ]', doc, re.MULTILINE))
    cited = 0
    for path, text in _repo_texts():
        for number in re.findall(r'INTERFACES(?:\.md)?(?:\]\([^)]*\))? §(\d+(?:\.\d+)*)',
                                 text):
            cited += 1
            assert number in headings, f'{path.relative_to(REPO)} cites §{number}'
        if path == DOC_PATH:
            own = re.sub(r'ARCHITECTURE(?:\.md)? §[\d.]+', '', text)
            for number in re.findall(r'§(\d+(?:\.\d+)*)', own):
                assert number in headings, f'docs/INTERFACES.md cites its own §{number}'
    assert cited, 'nothing in the repo cites docs/INTERFACES.md by section'


def test_relative_links_resolve(doc):
    for target in re.findall(r'\]\(([^)#:]+)(?:#[^)]*)?\)', doc):
        assert (DOC_PATH.parent / target).exists(), f'broken link {target}'
