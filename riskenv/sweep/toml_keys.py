"""Where a key of a TOML file is written, for error messages that name its line: the
line of a dotted key path (:func:`key_line`), the path as written (:func:`dotted`),
and a syntax error's place and line (:func:`syntax_message`)."""

from __future__ import annotations

import re
import tomllib

KeyPath = tuple[str | int, ...]


def syntax_message(text: str, source: str, err: tomllib.TOMLDecodeError) -> str:
    """``FILE:LINE:COL: key 'k': invalid TOML: <what> in '<the line>'``."""
    message = str(err)
    lines = text.splitlines()
    at = re.search(r"\s*\(at line (\d+), column (\d+)\)$", message)
    if at:
        line, where = int(at.group(1)), f"{at.group(1)}:{at.group(2)}"
    else:  # "(at end of document)": the last line that says anything
        line = max((i + 1 for i, s in enumerate(lines) if s.strip()), default=1)
        where = str(line)
    what = re.sub(r"\s*\(at [^)]*\)$", "", message)
    content = lines[line - 1].strip() if 0 < line <= len(lines) else ""
    key = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*=", content)
    named = f"key '{key.group(1)}': " if key else ""
    return f"{source}:{where}: {named}invalid TOML: {what} in {content!r}"


def dotted(path: KeyPath) -> str:
    """``("policy", 0, "options", "h")`` as ``policy[0].options.h``."""
    out = ""
    for seg in path:
        out += f"[{seg}]" if isinstance(seg, int) else (f".{seg}" if out else seg)
    return out


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


def key_line(text: str, path: KeyPath) -> int | None:
    """The 1-based line where the key at ``path`` is written (found by scanning the
    text), else that of the nearest enclosing key or table header, else ``None``."""
    if not path:
        return None
    lines = text.splitlines()
    headers = [(i, m.group(2).replace('"', "").replace(" ", ""), m.group(1) == "[[")
               for i, s in enumerate(lines) if (m := _HEADER.match(s))]  # fmt: skip
    lo, hi, found, keys = 0, (headers[0][0] if headers else len(lines)), None, list(path)
    arrays = [i for i, name, many in headers if many and name == keys[0]]
    if arrays and len(keys) > 1 and isinstance(keys[1], int):  # a table of [[key]]
        if keys[1] >= len(arrays):
            return None
        lo = arrays[keys[1]] + 1
        found, hi, keys = lo, next((i for i in arrays if i >= lo), len(lines)), keys[2:]
    for key in (k for k in keys if isinstance(k, str)):
        written = re.compile(
            rf"^\s*[\"']?{re.escape(key)}[\"']?\s*[=.]|[{{,]\s*{re.escape(key)}\s*="
        )
        hit = next((i for i in range(lo, hi) if written.search(lines[i])), None)
        if hit is not None:  # keys inside its inline table follow on this line or the next
            found, lo = hit + 1, hit
            continue
        table = next((i for i, name, _ in headers if i >= lo - 1 and name.split(".")[-1] == key
                      and (found is None or i < hi)), None)  # fmt: skip
        if table is None:
            break
        found, lo = table + 1, table + 1
        hi = next((i for i, *_ in headers if i > table), len(lines))
    return found
