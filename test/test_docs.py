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


def test_readme_names_the_paper_and_the_base_driver_diagnostics_rate():
    """Issue 14.12: the paper's real title, and the base driver's /diagnostics rate as declared."""
    from agv_base_driver.base_driver_node import SPECS
    readme = ' '.join((ROOT / 'README.md').read_text().split())
    assert ('*Dynamic Omnidirectional Vision Localization Using a Beacon Tracker Based on '
            'Particle Filter*') in readme
    period = next(spec.default for spec in SPECS if spec.name == 'diagnostics_period')
    assert 'base_driver %g Hz (`diagnostics_period` %g s)' % (1.0 / period, period) in readme
