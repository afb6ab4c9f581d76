#!/usr/bin/env python3
"""List the call sites that keep a panic reachable in a Cortex-M image.

The MCU image's release build is panic-never (its panic handler calls an undefined symbol,
so the link fails while any panic is reachable). To find out *which* call keeps a panic,
build the image with the normal handler and run this on it:

    cd firmware-sim/mcu && cargo build --release --features panic-report
    python3 tools/mcu-panic-sites.py firmware-sim/mcu/target/thumbv7em-none-eabihf/release/uav-fc-mcu

It disassembles the image (arm-none-eabi-objdump), takes every `core::panicking::*`
function and every `core`/`alloc` helper that branches to one (slice_index_fail,
expect_failed, panic_bounds_check, ...), and prints each branch to one of them from
outside those libraries, with the inlined call chain at that address (arm-none-eabi-addr2line
-i, so a panic inlined from heapless or core into policy-core shows its source line).
Exit status: 0 if no site was found, 1 if some were, 2 on a usage or tool error.
"""

import os
import re
import subprocess
import sys

FUNC = re.compile(r"^([0-9a-f]+) <(.+)>:$")
BRANCH = re.compile(r"^\s*([0-9a-f]+):\s+(?:[0-9a-f]{4}\s?){1,2}\s+(b[a-z.]*|cbn?z)\s.*<(.+?)(\+0x[0-9a-f]+)?>")
LIBS = ("core::", "<core::", "alloc::", "<alloc::", "compiler_builtins::")
# The panic handler and the formatting it uses are the destination, not a site.
HANDLER = ("rust_begin_unwind", "__rustc::rust_begin_unwind", "uav_fc_mcu::panic::panic")


def run(cmd):
    try:
        return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        sys.exit(f"error: {' '.join(cmd)}: {e}")


def main():
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: mcu-panic-sites.py ELF", file=sys.stderr)
        return 2
    elf = sys.argv[1]
    dis = run(["arm-none-eabi-objdump", "-d", "-C", elf])
    calls = []  # (caller, address, callee)
    func = None
    for line in dis.splitlines():
        m = FUNC.match(line)
        if m:
            func = m.group(2)
            continue
        m = BRANCH.match(line)
        if m and func:
            callee = m.group(3)
            if callee != func:
                calls.append((func, m.group(1), callee))

    panicky = {c for _, _, c in calls if c.startswith("core::panicking::")}
    changed = True
    while changed:
        changed = False
        for caller, _, callee in calls:
            if callee in panicky and caller.startswith(LIBS) and caller not in panicky:
                if "fmt" in caller and "panic" not in caller:
                    continue  # formatting called by a panic helper is not itself one
                panicky.add(caller)
                changed = True

    sites = [
        (caller, addr, callee)
        for caller, addr, callee in calls
        if callee in panicky and not caller.startswith(LIBS) and not caller.endswith(HANDLER)
    ]
    if not sites:
        print("no reachable panic call site found")
        return 0
    print(f"{len(sites)} call site(s) that can panic:")
    for caller, addr, callee in sites:
        chain = run(["arm-none-eabi-addr2line", "-e", elf, "-f", "-i", "-C", "0x" + addr])
        lines = chain.strip().splitlines()
        print(f"\n  {caller} at 0x{addr} -> {callee}")
        for fn, loc in zip(lines[0::2], lines[1::2]):
            loc = re.sub(r".*/registry/src/[^/]+/", "", loc)
            loc = re.sub(r"^/rustc/[0-9a-f]+/library/", "std:", loc)
            loc = loc.replace(os.getcwd() + "/", "")
            print(f"      {loc:<60} {fn}")
    return 1


if __name__ == "__main__":
    sys.exit(main())
