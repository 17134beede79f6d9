"""docs/validation.md lists every parameter's valid Range as the components declare it."""
import re
from pathlib import Path

from orchestration.local import COMPONENTS
from plant.component import PARAMETER

DOC = Path(__file__).resolve().parents[1] / "docs" / "validation.md"
BEGIN, END = "<!-- ranges: generated -->", "<!-- /ranges -->"


def ranges_table() -> str:
    """The Markdown table of every ranged parameter, per component, grouped by range."""
    lines = ["| FMU | valid range | parameters |", "| --- | --- | --- |"]
    for model in sorted(COMPONENTS):
        groups: dict[str, list[str]] = {}
        for v in COMPONENTS[model].variables:
            if v.causality == PARAMETER and v.valid is not None:
                groups.setdefault(v.valid.text, []).append(v.name)
        for text, names in groups.items():
            lines.append(f"| {model} | `{text}` | {', '.join(names)} |")
    return "\n".join(lines)


def test_the_documented_ranges_are_the_declared_ones():
    text = DOC.read_text()
    documented = re.search(re.escape(BEGIN) + r"\n(.*?)\n" + re.escape(END), text, re.S)
    assert documented, f"{DOC} lacks the {BEGIN} block"
    assert documented.group(1).strip() == ranges_table(), (
        "docs/validation.md is stale: replace its ranges block with tests."
        "test_docs_validation.ranges_table()")
