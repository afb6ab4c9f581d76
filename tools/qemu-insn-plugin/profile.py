#!/usr/bin/env python3
"""Per-function instruction profile of an MCU image window.

    python3 tools/qemu-insn-plugin/profile.py ELF PROFILE [TOP]

PROFILE is the `profile=` file of insn_count.c ("ADDR COUNT" lines); the addresses are mapped
to the ELF's function symbols (arm-none-eabi-nm, sizes included) and summed per function,
largest first. Prints share, count and demangled name of the TOP functions (default 25).
"""
import bisect
import subprocess
import sys


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    elf, path = sys.argv[1], sys.argv[2]
    top = int(sys.argv[3]) if len(sys.argv) == 4 else 25
    nm = subprocess.run(["arm-none-eabi-nm", "-S", "-C", "--defined-only", elf],
                        capture_output=True, text=True, check=True).stdout
    syms = []
    for line in nm.splitlines():
        parts = line.split(maxsplit=3)
        if len(parts) == 4 and parts[2] in "tTwW":
            start = int(parts[0], 16) & ~1
            syms.append((start, start + int(parts[1], 16), parts[3]))
    syms.sort()
    starts = [s[0] for s in syms]
    per = {}
    total = 0
    for line in open(path):
        a, c = line.split()
        pc, n = int(a, 16), int(c)
        total += n
        i = bisect.bisect_right(starts, pc) - 1
        name = syms[i][2] if i >= 0 and pc < syms[i][1] else f"?{pc:#x}"
        per[name] = per.get(name, 0) + n
    for name, n in sorted(per.items(), key=lambda kv: -kv[1])[:top]:
        print(f"{100 * n / max(total, 1):6.2f}% {n:>12} {name}")
    print(f"{'':7} {total:>12} in all")


if __name__ == "__main__":
    main()
