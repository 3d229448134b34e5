"""The README's Python example runs as printed (the README cannot rot)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2
    spaces = []
    for code in blocks:
        namespace: dict = {}
        exec(compile(code, str(README), "exec"), namespace)
        spaces.append(namespace)
    assert spaces[0]["run"].alpha_p.min() > 0.0  # the barrier example stays inside (0, 1)
    rec = spaces[1]["rec"]  # the robot example converges without a QP fallback
    assert rec.error_p[-1] < 0.1 * rec.error_p[0] and rec.fallbacks == 0
