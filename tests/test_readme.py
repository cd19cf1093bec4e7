"""The README's library example runs as printed."""

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

README = Path(__file__).resolve().parents[1] / "README.md"


def test_first_python_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    namespace = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    result = namespace["result"]
    assert result.E.shape == (6,)
    assert namespace["law"].achieved_pole_radius < 0.4


def test_ci_runs_the_readme_test_command():
    text = README.read_text()
    after_marker = text.split("<!-- ci: test command -->", 1)[1]
    command = next(line for line in after_marker.splitlines() if "pytest" in line)
    assert "pip install" in command and (".[test]" in command or ".[test," in command)
