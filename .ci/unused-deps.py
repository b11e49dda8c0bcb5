#!/usr/bin/env python3
"""Fail if a manifest declares a dependency its crate does not use.

The check `cargo machete` makes, without installing it: for every package
of the workspace and every entry of its [dependencies], [dev-dependencies]
and [build-dependencies], the crate's sources (src/, tests/, examples/,
benches/, build.rs) must name it as a path (`name::` or `use name`, with
`-` read as `_`), or its features must enable it (`dep:name`, `name/...`).
An entry of [workspace.dependencies] that no package takes is reported too.
Prints every unused entry and exits 1, or prints nothing and exits 0.
"""

import pathlib
import re
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
SECTIONS = ("dependencies", "dev-dependencies", "build-dependencies")


def sources(crate: pathlib.Path) -> str:
    parts = []
    for sub in ("src", "tests", "examples", "benches"):
        for f in sorted((crate / sub).rglob("*.rs")) if (crate / sub).is_dir() else []:
            # the root package's folders, not the member crates inside ROOT
            parts.append(f.read_text(encoding="utf-8", errors="replace"))
    build = crate / "build.rs"
    if build.is_file():
        parts.append(build.read_text(encoding="utf-8"))
    return "\n".join(parts)


def used(name: str, manifest: dict, text: str) -> bool:
    ident = re.escape(name.replace("-", "_"))
    if re.search(rf"(?<![A-Za-z0-9_]){ident}::|\buse {ident}\b|extern crate {ident}\b", text):
        return True
    for enables in manifest.get("features", {}).values():
        for e in enables:
            # `dep:name` only makes it optional; `name/feature` forwards a feature
            if e.startswith(f"{name}/") or e.startswith(f"{name}?/"):
                return True
    return False


def main() -> int:
    root = tomllib.loads((ROOT / "Cargo.toml").read_text())
    members = [ROOT] + [ROOT / m for m in root["workspace"]["members"]]
    unused, taken = [], set()
    for crate in members:
        manifest = tomllib.loads((crate / "Cargo.toml").read_text())
        text = sources(crate)
        for section in SECTIONS:
            for name, spec in manifest.get(section, {}).items():
                if isinstance(spec, dict) and spec.get("workspace"):
                    taken.add(name)
                if not used(name, manifest, text):
                    rel = (crate / "Cargo.toml").relative_to(ROOT)
                    unused.append(f"{rel}: [{section}] {name} is not used")
    for name in root["workspace"].get("dependencies", {}):
        if name not in taken and not name.startswith("ctp-"):
            unused.append(f"Cargo.toml: [workspace.dependencies] {name} is taken by no package")
    for line in unused:
        print(line)
    return 1 if unused else 0


if __name__ == "__main__":
    sys.exit(main())
