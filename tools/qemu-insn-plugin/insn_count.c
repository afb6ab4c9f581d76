/*
 * insn_count: a QEMU TCG plugin that counts the guest instructions executed between an
 * entry of one function and the next entry of another (the image's `decision_begin` and
 * `decision_end` markers, say), and reports the count per window: number, mean, min, max.
 *
 *   gcc -shared -fPIC -O2 -o libinsn_count.so insn_count.c
 *   qemu-system-arm ... -plugin ./libinsn_count.so,begin=0x8001234,end=0x8001240,out=x.json
 *
 * Arguments: begin=ADDR, end=ADDR (hex or decimal; a Thumb bit is ignored), out=FILE
 * (default: QEMU's log, i.e. stderr), label=NAME (copied into the output).
 * Output: one JSON object {"label", "windows", "mean", "min", "max", "total", "unmatched"}.
 *
 * Every instruction adds 1 to a counter (an inline TCG op, no helper call); the marker
 * instructions get a callback that snapshots it. A window's count therefore covers the
 * instructions from the begin marker's first instruction up to, not including, the end
 * marker's first one: the begin marker's own body (2 instructions in the image) included.
 * QEMU translates guest code deterministically, so the counts are exactly repeatable.
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qemu-plugin-api.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t executed;        /* instructions executed so far */
static uint64_t begin_addr = UINT64_MAX, end_addr = UINT64_MAX;
static uint64_t window_start;
static int inside;
static uint64_t windows, total, min_count = UINT64_MAX, max_count, unmatched;
static const char *out_path;
static const char *label = "window";

static void on_begin(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (inside) {
        unmatched++; /* a begin without an end: restart the window */
    }
    inside = 1;
    window_start = executed;
}

static void on_end(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (!inside) {
        unmatched++;
        return;
    }
    uint64_t n = executed - window_start;
    inside = 0;
    windows++;
    total += n;
    if (n < min_count) {
        min_count = n;
    }
    if (n > max_count) {
        max_count = n;
    }
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        if (pc == begin_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        if (pc == end_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &executed, 1);
    }
}

static void on_qemu_exit(qemu_plugin_id_t id, void *udata)
{
    (void)id;
    (void)udata;
    char buf[512];
    double mean = windows ? (double)total / (double)windows : 0.0;
    snprintf(buf, sizeof buf,
             "{\"label\": \"%s\", \"windows\": %" PRIu64 ", \"mean\": %.1f, \"min\": %" PRIu64
             ", \"max\": %" PRIu64 ", \"total\": %" PRIu64 ", \"unmatched\": %" PRIu64 "}\n",
             label, windows, mean, windows ? min_count : 0, max_count, total, unmatched);
    FILE *f = out_path ? fopen(out_path, "w") : NULL;
    if (f) {
        fputs(buf, f);
        fclose(f);
    } else {
        qemu_plugin_outs(buf);
    }
}

static int parse_addr(const char *text, uint64_t *addr)
{
    char *end = NULL;
    unsigned long long v = strtoull(text, &end, 0);
    if (end == text || *end != '\0') {
        return -1;
    }
    *addr = (uint64_t)v & ~(uint64_t)1; /* Thumb bit */
    return 0;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        int bad = 0;
        if (strncmp(a, "begin=", 6) == 0) {
            bad = parse_addr(a + 6, &begin_addr);
        } else if (strncmp(a, "end=", 4) == 0) {
            bad = parse_addr(a + 4, &end_addr);
        } else if (strncmp(a, "out=", 4) == 0) {
            out_path = a + 4;
        } else if (strncmp(a, "label=", 6) == 0) {
            label = a + 6;
        } else {
            bad = 1;
        }
        if (bad) {
            fprintf(stderr, "insn_count: bad argument '%s' (use begin=, end=, out=, label=)\n", a);
            return -1;
        }
    }
    if (begin_addr == UINT64_MAX || end_addr == UINT64_MAX) {
        fprintf(stderr, "insn_count: begin= and end= are required\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, on_qemu_exit, NULL);
    return 0;
}
