"""``workbench settings SOLVER``: every setting of a solver, from its one declaration.

The listing and the settings tables in docs/*.md come from the same rows
(:meth:`~workbench.solvers.settings.SettingTable.rows`): the docs hold each table between the markers
``<!-- settings: NAME -->`` and ``<!-- /settings -->``, written by ``workbench settings NAME
--write-docs FILE`` (and a test checks that they are what the code declares).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

from workbench.errors import InputError
from workbench.files import atomic_write_text
from workbench.solvers.registry import get_solver
from workbench.solvers.settings import markdown_table, value_text


def settings_listing(solver_name: str, case=None, profile: str = "default", width: int = 100) -> str:
    """The settings as text: per setting its name, type, default (resolved for ``case`` when one is
    given), what is allowed and unit, then its help, indented."""
    solver = get_solver(solver_name)
    table = solver.settings
    resolved = solver.default_settings(case, profile) if case is not None else None
    head = f"{solver.name}: {len(table)} settings"
    if case is not None:
        head += f" (defaults for {case.name}, profile {profile})"
    lines = [head, "override one with --set NAME=VALUE (values in TOML: 0.2, true, \"text\")", ""]
    for s in table:
        default = s.default_shown() if resolved is None else value_text(resolved[s.name])
        unit = f" in {s.unit}" if s.unit else ""
        lines.append(f"{s.name}: {s.type_name}{unit}, default {default}; allowed: {s.allowed()}")
        lines.extend(textwrap.wrap(s.help, width=width, initial_indent="    ", subsequent_indent="    "))
    return "\n".join(lines)


BLOCK = re.compile(r"(<!-- settings: (?P<name>[\w. -]+?) -->\n)(?P<body>.*?)(<!-- /settings -->)", re.S)


def docs_tables(text: str) -> dict[str, str]:
    """The generated settings tables a document holds: solver name -> table text."""
    return {m["name"].strip(): m["body"].strip("\n") for m in BLOCK.finditer(text)}


def generated_table(names: str) -> str:
    """The Markdown table of the solvers named (separated by spaces), as the code declares them."""
    return markdown_table({name: get_solver(name).settings for name in names.split()})


def write_docs_tables(path: Path) -> list[str]:
    """Rewrite every settings table of ``path`` from the code's declarations; the solvers it named."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    names = list(docs_tables(text))
    if not names:
        raise InputError(path, None, "holds no settings table", "<!-- settings: SOLVER --> ... <!-- /settings -->")
    new = BLOCK.sub(lambda m: f"{m[1]}{generated_table(m['name'])}\n{m[4]}", text)
    if new != text:
        atomic_write_text(path, new)
    return names
