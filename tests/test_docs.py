"""The worked example of docs/api.md runs as written."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_the_custom_env_example_runs(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)
    out = capsys.readouterr().out
    assert "forward mean episode length" in out and "backward mean episode length" in out
    for result in scope["results"].values():
        assert len(result.metrics) == 60 and set(result.metrics.seed) == {0, 1}
