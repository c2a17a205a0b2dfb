"""Static checks of docker/ (no Docker engine on these machines): what can be checked without building."""

from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / 'docker' / 'Dockerfile'


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line or line.startswith('-'):
            continue
        m = re.fullmatch(r'([A-Za-z0-9_.\-]+)(\[[^\]]*\])?==([^\s;]+)', line)
        assert m, f'{path.name}: not an exact pin: {line!r}'
        pins[m.group(1).lower().replace('_', '-')] = m.group(3)
    return pins


def _instructions():
    text = DOCKERFILE.read_text().replace('\\\n', ' ')
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith('#'):
            op, _, rest = line.partition(' ')
            yield op.upper(), rest.strip()


def test_base_image_is_the_official_ros_jazzy():
    froms = [rest for op, rest in _instructions() if op == 'FROM']
    assert froms == ['ros:jazzy']


def test_every_copy_source_exists():
    copies = [rest for op, rest in _instructions() if op == 'COPY']
    assert copies, 'no COPY in the Dockerfile'
    for rest in copies:
        *sources, _dest = shlex.split(rest)
        for src in sources:
            assert not src.startswith('--'), f'unexpected COPY flag {src}'
            assert (ROOT / src).exists(), f'COPY source {src} does not exist'


def test_every_requirement_file_pins_exactly_what_the_lock_pins():
    lock = _pins(ROOT / 'requirements' / 'lock.txt')
    files = [*sorted((ROOT / 'requirements').glob('*.txt')), ROOT / 'docker' / 'requirements-image.txt']
    for path in files:
        if path.name in ('lock.txt', 'pip.txt'):
            continue
        for name, version in _pins(path).items():
            assert name in lock, f'{path.name}: {name} is not in requirements/lock.txt'
            assert lock[name] == version, f'{path.name}: {name}=={version} but lock pins {lock[name]}'


def test_image_installs_the_pinned_image_requirements_without_touching_apt_numpy():
    runs = ' '.join(rest for op, rest in _instructions() if op == 'RUN')
    assert 'docker/requirements-image.txt' in runs
    assert '--no-deps' in runs
    assert 'numpy' not in _pins(ROOT / 'docker' / 'requirements-image.txt')


def test_entrypoint_sources_ros_then_the_workspace_overlay():
    workdir = [rest for op, rest in _instructions() if op == 'WORKDIR'][-1]
    entry = (ROOT / 'docker' / 'entrypoint.sh').read_text()
    ros = entry.index('source /opt/ros/jazzy/setup.bash')
    overlay = entry.index(f'source {workdir}/ros2_ws/install/setup.bash')
    assert ros < overlay
    assert 'exec "$@"' in entry
    build = ' '.join(rest for op, rest in _instructions() if op == 'RUN' and 'colcon build' in rest)
    assert 'source /opt/ros/jazzy/setup.bash' in build and 'cd ros2_ws' in build
    assert any(op == 'ENTRYPOINT' and '/entrypoint.sh' in rest for op, rest in _instructions())


def _entry_points(pkg: str) -> set[str]:
    tree = ast.parse((ROOT / 'ros2_ws' / 'src' / pkg / 'setup.py').read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and ' = ' in node.value:
            names.add(node.value.split(' = ')[0].strip())
    return names


def test_compose_runs_declared_executables_with_shipped_parameter_files_on_one_domain():
    compose = yaml.safe_load((ROOT / 'docker' / 'compose.yaml').read_text())
    services = compose['services']
    assert len(services) >= 5
    domains = set()
    for name, svc in services.items():
        domains.add(str(svc['environment']['ROS_DOMAIN_ID']))
        argv = shlex.split(svc['command'])
        assert argv[:2] == ['ros2', 'run'], name
        pkg, exe = argv[2], argv[3]
        assert exe in _entry_points(pkg), f'{name}: {pkg} declares no executable {exe}'
        for i, arg in enumerate(argv):
            if arg == '--params-file':
                m = re.fullmatch(r'.*/install/([^/]+)/share/\1/(config/.+)', argv[i + 1])
                assert m, argv[i + 1]
                assert (ROOT / 'ros2_ws' / 'src' / m.group(1) / m.group(2)).is_file(), argv[i + 1]
    assert len(domains) == 1
    profiles = {svc['environment']['FASTRTPS_DEFAULT_PROFILES_FILE'] for svc in services.values()}
    for profile in profiles:
        m = re.fullmatch(r'.*/install/([^/]+)/share/\1/(config/.+)', profile)
        assert m and (ROOT / 'ros2_ws' / 'src' / m.group(1) / m.group(2)).is_file(), profile


#: What the image installs with apt besides rosdep: tools of the image, not dependencies of a package (pip for the
#: pip-only libraries, the MCAP storage plugin of `ros2 bag`).
IMAGE_APT_TOOLS = frozenset({'python3-pip', 'ros-jazzy-rosbag2-storage-mcap'})


def _runs() -> list[str]:
    return [rest for op, rest in _instructions() if op == 'RUN']


def test_ros_dependencies_come_from_the_package_manifests_via_rosdep():
    from catkin_pkg.package import parse_package

    ops = list(_instructions())
    install = [i for i, (op, rest) in enumerate(ops) if op == 'RUN' and 'rosdep install' in rest]
    assert len(install) == 1, 'one RUN with rosdep install'
    run = ops[install[0]][1]
    argv = shlex.split(run.split('rosdep install', 1)[1].split('&&', 1)[0])
    assert argv[:2] == ['--from-paths', 'ros2_ws/src'] and '--ignore-src' in argv and '-y' in argv, argv
    assert run.index('rosdep update') < run.index('rosdep install')
    assert run.index('apt-get update') < run.index('rosdep install')  # rosdep installs with apt
    # the manifests are in the image before rosdep reads them
    copy = next(i for i, (op, rest) in enumerate(ops) if op == 'COPY' and shlex.split(rest)[0] == 'ros2_ws/src')
    assert copy < install[0]
    # no hand-kept list of what the manifests declare: apt installs only the image's own tools
    apt = []
    for rest in _runs():
        for part in rest.split('&&'):
            words = shlex.split(part)
            if words[:2] == ['apt-get', 'install']:
                apt += [w for w in words[2:] if not w.startswith('-')]
    assert set(apt) == IMAGE_APT_TOOLS, apt
    declared = set()
    for pkg in ('nonplanar_msgs_py', 'nonplanar_safety', 'nonplanar_sim_bridge', 'nonplanar_bringup'):
        manifest = parse_package(str(ROOT / 'ros2_ws' / 'src' / pkg / 'package.xml'))
        declared |= {d.name for d in manifest.exec_depends}
    assert not {a.removeprefix('ros-jazzy-').replace('-', '_') for a in apt} & declared
    assert not set(apt) & declared


def test_pip_only_libraries_are_what_the_image_installs_with_pip():
    from test_manifests import PIP_ONLY  # tests/ is on sys.path (conftest.py)

    image = _pins(ROOT / 'docker' / 'requirements-image.txt')
    missing = sorted(dist for dist, _why in PIP_ONLY.values() if dist not in image)
    assert not missing, f'docker/requirements-image.txt lacks the pip-only libraries {missing}'
