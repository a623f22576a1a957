"""The documentation a user reads stays true to the code."""
import subprocess
from pathlib import Path

from omni_testing.processes import find_executable
from test_workspace import PACKAGES, console_scripts

ROOT = Path(__file__).resolve().parents[1]


def test_parameter_tables_match_the_declarations():
    result = subprocess.run([find_executable('omni_lab', 'parameter_docs'), '--check',
                             str(ROOT / 'docs' / 'PARAMETERS.md')], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_readme_names_every_executable():
    readme = (ROOT / 'README.md').read_text()
    missing = ['%s %s' % (package, script) for package in PACKAGES
               for script in console_scripts(package)
               if '`%s`' % script not in readme and ' %s ' % script not in readme]
    assert not missing, 'README does not mention: %s' % ', '.join(missing)
