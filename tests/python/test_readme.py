"""The README's Python example runs as printed and reaches the desired pose."""

import re
from pathlib import Path

import mivs

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_example_converges(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert blocks, "README.md: no ```python block"
    names = {}
    exec(compile(blocks[0], "README.md", "exec"), names)  # noqa: S102 - the project's own README
    et, er = mivs.pose_error(names["w_T_c"], names["w_T_cd"])
    assert et < 1e-3 and er < 0.1, (et, er)
    assert capsys.readouterr().out.strip().startswith("(")  # it prints the final error
