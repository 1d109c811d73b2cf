#!/usr/bin/env python3
"""Checks that every #include "..." of the project points the allowed way (docs/architecture.md).

Each source file belongs to the target of the deepest folder below that owns it; each quoted
include is resolved against the targets' public include folders (and the including file's own
folder); an include of another target's header is allowed only if that target is in the
including target's list below. Exits 1 naming every include that climbs against the direction.
"""
import pathlib
import re
import sys

# target: (folder, public include folder or None, targets it may include)
TARGETS = {
    "base": ("base", "base/include", []),
    "capture": ("capture", "capture/include", ["base"]),
    "capture_strategies": ("capture/strategies", "capture/strategies/include", ["capture", "base"]),
    "capture_sim": ("capture/sim", "capture/sim/include", ["capture", "base"]),
    "capture_gphoto2": ("capture/gphoto2", "capture/gphoto2/include", ["capture", "base"]),
    "capture_emulator": ("capture/emulator", "capture/emulator/include", ["capture_sim", "capture", "base"]),
    "config": ("config", "config/include", ["capture_gphoto2", "capture_strategies", "capture", "base"]),
    "hdr": ("hdr", "hdr/include", ["capture_strategies", "capture", "base"]),
    "products": ("products", "products/include", ["hdr", "capture_sim", "capture_strategies", "capture", "base"]),
    "storage": ("storage", "storage/include", ["products", "hdr", "capture_strategies", "capture", "base"]),
    "mqtt": ("mqtt", "mqtt/include", ["products", "storage", "hdr", "config", "capture_strategies", "capture", "base"]),
    "daemon": ("daemon", "daemon/include",
               ["mqtt", "storage", "products", "hdr", "config", "capture_gphoto2", "capture_sim", "capture_strategies", "capture",
                "base"]),
    "bench": ("bench/harness", "bench/harness/include",
              ["products", "hdr", "capture_sim", "capture_strategies", "capture", "base"]),
    "bench_micro": ("bench/micro", None,
                    ["daemon", "mqtt", "storage", "products", "hdr", "config", "capture_emulator", "capture_gphoto2",
                     "capture_sim", "capture_strategies", "capture", "base"]),
    "skyprobed": ("skyprobed", None, ["daemon", "config", "base"]),
    "cli": ("cli", None,
            ["bench", "storage", "products", "hdr", "config", "capture_emulator", "capture_gphoto2", "capture_sim",
             "capture_strategies", "capture", "base"]),
}
GENERATED = {"skyprobe/version.hpp"}  # the build's own header, open to every target
SOURCES = (".cpp", ".hpp", ".h", ".c")


def owner(path: pathlib.Path, root: pathlib.Path):
    rel = path.relative_to(root).as_posix()
    best = None
    for name, (folder, _, _) in TARGETS.items():
        if rel.startswith(folder + "/") and (best is None or len(folder) > len(TARGETS[best][0])):
            best = name
    return best


def main() -> int:
    root = pathlib.Path(__file__).resolve().parent.parent
    headers = {}  # include text -> target
    for name, (_, include, _) in TARGETS.items():
        if include and (root / include).is_dir():
            for h in (root / include).rglob("*"):
                if h.suffix in SOURCES:
                    headers[h.relative_to(root / include).as_posix()] = name
    problems = []
    include_re = re.compile(r'^\s*#\s*include\s+"([^"]+)"')
    for path in sorted(root.rglob("*")):
        if path.suffix not in SOURCES or not path.is_file():
            continue
        rel = path.relative_to(root).as_posix()
        if rel.startswith(("build", ".git", "out/")) or "/build" in rel.split("/")[0]:
            continue
        me = owner(path, root)
        if me is None:
            continue  # tests/ and anything outside the targets' folders
        allowed = set(TARGETS[me][2]) | {me}
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            m = include_re.match(line)
            if not m:
                continue
            text = m.group(1)
            if text in GENERATED or (path.parent / text).exists():
                continue  # the build's version header, or a private header beside the file
            target = headers.get(text)
            if target is None:
                problems.append(f"{rel}:{number}: \"{text}\" is no target's public header")
            elif target not in allowed:
                problems.append(f"{rel}:{number}: {me} may not include {target}'s \"{text}\"")
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"check_includes: {len(problems)} include(s) against the allowed direction", file=sys.stderr)
        return 1
    print("check_includes: every include points the allowed way")
    return 0


if __name__ == "__main__":
    sys.exit(main())
