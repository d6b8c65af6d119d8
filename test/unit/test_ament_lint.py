# Copyright 2026 thermal_piml_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The ament_python template's linters as tests: ament_flake8, ament_pep257, copyright.

ament_flake8 and ament_pep257 run from their ros-jazzy wheels with ament's configuration.
ament_copyright has no wheel: :func:`test_copyright` checks what it checks for the apache2
license (a copyright notice and the Apache-2.0 header in each file's first comment block).
"""
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent      # test/unit/ -> repository
PATHS = ['thermal_piml_ros', 'training', 'test', 'scripts', 'launch', 'setup.py']
COPYRIGHT = re.compile(r'^Copyright (\d{4}(-\d{4})?,? )+\S.*$')
APACHE_LINES = [
    'Licensed under the Apache License, Version 2.0 (the "License");',
    'you may not use this file except in compliance with the License.',
    'You may obtain a copy of the License at',
    '',
    '    http://www.apache.org/licenses/LICENSE-2.0',
    '',
    'Unless required by applicable law or agreed to in writing, software',
    'distributed under the License is distributed on an "AS IS" BASIS,',
    'WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.',
    'See the License for the specific language governing permissions and',
    'limitations under the License.',
]
APACHE_HEADER = ' '.join(' '.join(APACHE_LINES).split())


def _paths():
    return [str(ROOT / p) for p in PATHS]


@pytest.mark.linter
def test_flake8():
    # In a fresh interpreter: flake8 forks its workers, and this process has JAX's threads.
    r = subprocess.run([sys.executable, '-c',
                        'import sys; from ament_flake8.main import main; sys.exit(main())',
                        *_paths()], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, 'ament_flake8 findings:\n' + r.stdout[-5000:] + r.stderr[-2000:]


@pytest.mark.linter
def test_pep257():
    from ament_pep257.main import main
    assert main(argv=_paths()) == 0, 'ament_pep257 findings (printed above)'


def first_comment_block(text: str) -> list:
    """Return the leading ``#`` comment lines (after a shebang), markers stripped."""
    out = []
    for line in text.splitlines():
        if line.startswith('#!') and not out:
            continue
        if not line.startswith('#'):
            break
        out.append(line[1:].strip())
    return out


def copyright_problem(text: str):
    """Return why the text lacks the copyright notice and Apache-2.0 header (None: has both)."""
    block = first_comment_block(text)
    if not block or not COPYRIGHT.match(block[0]):
        return 'no copyright notice in the first comment block'
    if ' '.join(' '.join(block[1:]).split()) != APACHE_HEADER:
        return 'the Apache-2.0 license header does not follow the copyright notice'
    return None


def test_copyright_check_refuses_what_ament_copyright_refuses():
    good = '# Copyright 2026 someone\n#\n' + ''.join(
        f'# {line}\n'.replace('# \n', '#\n') for line in APACHE_LINES) + '"""Doc."""\n'
    assert copyright_problem(good) is None
    assert copyright_problem('"""Doc."""\n') is not None
    assert copyright_problem(good.replace('2.0', '3.0')) is not None
    assert copyright_problem(good.replace('Copyright 2026', 'Copyleft 2026')) is not None


@pytest.mark.linter
def test_copyright():
    files = subprocess.run(['git', 'ls-files', '*.py', '*CMakeLists.txt'], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()
    assert files
    bad = {f: p for f in files if (p := copyright_problem((ROOT / f).read_text()))}
    assert not bad, bad


def test_license_file():
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text
